# burdencal_datasets: the virtual lab (renders the experiments from known physics).
add_library(burdencal_datasets
  src/camera.cpp
  src/lab_drop.cpp
  src/lab_roll.cpp
  src/lab_tilt.cpp
  src/lab_heap.cpp
  src/lab_drum.cpp
  src/lab_session.cpp
  src/side_view.cpp
)
target_include_directories(burdencal_datasets PUBLIC include)
find_package(OpenMP REQUIRED)
target_link_libraries(burdencal_datasets PUBLIC burdencal_io Eigen3::Eigen ${OpenCV_LIBS} nlohmann_json::nlohmann_json
                      PRIVATE OpenMP::OpenMP_CXX)
