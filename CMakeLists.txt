cmake_minimum_required(VERSION 3.22)
project(burdencal VERSION 0.1.0 LANGUAGES CXX)

# burdencal: lab media -> measured DEM parameters (see README.md, ../shared/DESIGN.md).
# One library target per folder; the dependency graph below is one-way:
#   io <- imaging <- datasets <- cli, tests

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(BURDENCAL_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
if(BURDENCAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d)
find_package(Ceres REQUIRED)
find_package(NLopt REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS CXX)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(Catch2 2 REQUIRED)
find_package(MPI REQUIRED COMPONENTS CXX)

add_compile_options(-Wall -Wextra)

add_subdirectory(io)
add_subdirectory(sim)
add_subdirectory(imaging)
add_subdirectory(datasets)
add_subdirectory(calib)
add_subdirectory(cli)
add_subdirectory(bench)

include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()

# Precompiled headers: the standard, JSON, fmt and Eigen headers that most files include take about
# half of each file's compile time; CI builds twice (Release and the sanitizers), from scratch.
# Every file still includes what it uses, so a build with the option OFF checks that.
option(BURDENCAL_PCH "Precompile the common headers of each target" ON)
if(BURDENCAL_PCH)
  set(burdencal_common_headers <algorithm> <cmath> <filesystem> <map> <string> <vector>
      <fmt/format.h> <nlohmann/json.hpp> <Eigen/Dense>)
  foreach(target burdencal_imaging burdencal_datasets burdencal_calib burdencal)
    target_precompile_headers(${target} PRIVATE ${burdencal_common_headers})
  endforeach()
  if(BUILD_TESTING)
    target_precompile_headers(burdencal_tests PRIVATE ${burdencal_common_headers} <catch2/catch.hpp>)
    # Catch2's main is compiled from the header under CATCH_CONFIG_MAIN, which a precompiled
    # catch.hpp would have seen without.
    set_source_files_properties(tests/test_main.cpp TARGET_DIRECTORY burdencal_tests
                                PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
  endif()
endif()
