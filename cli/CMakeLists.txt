add_executable(burdencal main.cpp)
target_link_libraries(burdencal PRIVATE burdencal_datasets burdencal_imaging burdencal_io CLI11::CLI11)
