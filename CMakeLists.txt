cmake_minimum_required(VERSION 3.20)
project(nslslam VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(NSL_WERROR "Treat warnings as errors on nslslam targets" ON)
option(NSL_ASAN "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(NSL_TSAN "Build with ThreadSanitizer" OFF)
option(NSL_BUILD_TESTS "Build the GoogleTest suite" ON)
option(NSL_BUILD_BENCHMARKS "Build the Google Benchmark micro-benchmarks" OFF)
option(NSL_NATIVE "Compile for the build machine's CPU (-march=native)" OFF)

if(NSL_ASAN AND NSL_TSAN)
  message(FATAL_ERROR "NSL_ASAN and NSL_TSAN cannot be combined")
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(NslTargets)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)

add_subdirectory(src/core)
add_subdirectory(src/io)
add_subdirectory(src/eval)
add_subdirectory(src/app)

if(NSL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(NSL_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
