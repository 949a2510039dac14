cmake_minimum_required(VERSION 3.25)
project(vision_nav VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

option(VN_WERROR "Treat compiler warnings as errors" ON)
set(VN_SANITIZE "" CACHE STRING "Sanitizers: '' | 'address,undefined' | 'thread'")
option(VN_BUILD_TESTS "Build the unit and integration tests" ON)
option(VN_BUILD_BENCH "Build the benchmarks under bench/" ON)
option(VN_FUZZ "Build the libFuzzer targets under fuzz/ (needs clang)" OFF)

find_program(VN_CCACHE ccache)
if(VN_CCACHE)
  set(CMAKE_C_COMPILER_LAUNCHER ${VN_CCACHE})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${VN_CCACHE})
endif()

include(cmake/Dependencies.cmake)
include(cmake/Module.cmake)

# Modules under src/: each folder with a CMakeLists.txt defines vn_<folder>. Globbed so that a new
# module is one folder, not an edit here; CMake resolves link names after all folders are read.
vn_add_subdirs(${CMAKE_SOURCE_DIR}/src/*)

add_subdirectory(apps)

if(VN_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VN_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(VN_FUZZ)
  add_subdirectory(fuzz)
endif()
include(cmake/Packaging.cmake)
