# burdencal_imaging: media input, tracking, trajectory fits and the four lab measurements.
add_library(burdencal_imaging
  src/media.cpp
  src/tracker.cpp
  src/fit.cpp
  src/drop.cpp
  src/roll.cpp
  src/tilt.cpp
  src/heap.cpp
  src/drum.cpp
  src/level.cpp
  src/session.cpp
)
target_include_directories(burdencal_imaging PUBLIC include)
target_link_libraries(burdencal_imaging
  PUBLIC burdencal_io ${OpenCV_LIBS} Eigen3::Eigen
  PRIVATE Ceres::ceres NLopt::nlopt)
