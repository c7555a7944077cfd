# burdencal_io: errors that carry file/field/value, atomic output files, JSON and HDF5 writers.
add_library(burdencal_io src/atomic_file.cpp src/h5_table.cpp)
target_include_directories(burdencal_io PUBLIC include)
target_link_libraries(burdencal_io PUBLIC nlohmann_json::nlohmann_json fmt::fmt
                                   PRIVATE ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES})
target_include_directories(burdencal_io PRIVATE ${HDF5_INCLUDE_DIRS})
