# burdencal_calib: heap observables, run database, surrogate, design, the heap calibration.
add_library(burdencal_calib
  src/heap_observables.cpp
  src/run_database.cpp
  src/gaussian_process.cpp
  src/design.cpp
  src/problem.cpp
  src/calibration.cpp
  src/campaign.cpp
  src/export.cpp
  src/validate.cpp
  src/furnace.cpp
  src/furnace_deck.cpp
  src/diagnosis.cpp
  src/heap_candidates.cpp
  src/shape_kind.cpp
  src/heap_session.cpp
)
target_include_directories(burdencal_calib PUBLIC include)
target_link_libraries(burdencal_calib PUBLIC burdencal_sim burdencal_imaging burdencal_datasets
                                             burdencal_io Eigen3::Eigen NLopt::nlopt Ceres::ceres
                                      PRIVATE ${HDF5_C_LIBRARIES} ${HDF5_LIBRARIES})
target_include_directories(burdencal_calib PRIVATE ${HDF5_INCLUDE_DIRS})
