add_executable(burdencal main.cpp sim_commands.cpp fit_commands.cpp campaign_command.cpp export_commands.cpp furnace_command.cpp diagnose_command.cpp bench_dem.cpp)
target_link_libraries(burdencal PRIVATE burdencal_sim burdencal_calib burdencal_datasets burdencal_imaging burdencal_io CLI11::CLI11 MPI::MPI_CXX)
