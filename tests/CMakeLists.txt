# burdencal_tests: one Catch2 (v2) binary; tags [unit] [physics] [accuracy] [real] [cli] [calib] [mpi] [slow].
add_executable(burdencal_tests
  test_main.cpp
  test_io.cpp
  test_fit.cpp
  test_media.cpp
  test_tracker.cpp
  test_drop.cpp
  test_roll.cpp
  test_tilt.cpp
  test_heap.cpp
  test_drum.cpp
  test_real_media.cpp
  test_cli.cpp
  test_sim.cpp
  test_liggghts.cpp
  test_heap_sim.cpp
  test_clump.cpp
  test_calib.cpp
  test_export.cpp
  test_furnace.cpp test_diagnose.cpp
)
target_link_libraries(burdencal_tests PRIVATE burdencal_calib burdencal_sim burdencal_datasets burdencal_imaging burdencal_io Catch2::Catch2)
# The real clips of ../shared/data/real are read in place (see its README).
set(BURDENCAL_REAL_DATA "" CACHE PATH "folder with the real media (shared/data/real)")
if(NOT BURDENCAL_REAL_DATA)
  foreach(candidate "${CMAKE_SOURCE_DIR}/../shared/data/real" "/work/shared/data/real")
    if(EXISTS "${candidate}/README.md")
      get_filename_component(BURDENCAL_REAL_DATA "${candidate}" ABSOLUTE)
      break()
    endif()
  endforeach()
endif()
target_compile_definitions(burdencal_tests PRIVATE
  BURDENCAL_CLI="$<TARGET_FILE:burdencal>"
  BURDENCAL_REAL_DATA="${BURDENCAL_REAL_DATA}"
  BURDENCAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(burdencal_tests burdencal)
add_test(NAME unit COMMAND burdencal_tests "[unit]")
add_test(NAME accuracy COMMAND burdencal_tests "[accuracy]")
add_test(NAME real COMMAND burdencal_tests "[real]")
add_test(NAME cli COMMAND burdencal_tests "[cli]")
add_test(NAME physics COMMAND burdencal_tests "[physics]")
add_test(NAME calib COMMAND burdencal_tests "[calib]")
