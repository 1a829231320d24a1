cmake_minimum_required(VERSION 3.25)
project(HandStation VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(HS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(HS_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
option(HS_BUILD_TESTS "Build the GoogleTest suites" ON)
option(HS_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

include(cmake/HandStationOptions.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)

if(HS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

# One static library per folder; the order follows the dependency direction.
add_subdirectory(core)
add_subdirectory(capture)
add_subdirectory(model)
# reconstruct/ arrives with the reconstruction issue.
add_subdirectory(sim)
add_subdirectory(catalogue)
add_subdirectory(web)
add_subdirectory(station)

if(HS_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(HS_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
