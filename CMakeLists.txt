cmake_minimum_required(VERSION 3.25)
project(codiff VERSION 0.1.0 LANGUAGES CXX)

# codiff: a simulation-in-the-loop testbed for robust collaborative 3D object detection.
# Modules are listed in dependency order; each links only downward: sim -> lidar -> pipeline -> tools.

option(CODIFF_WERROR "Treat compiler warnings as errors (-DCODIFF_WERROR=OFF turns it off)" ON)
option(CODIFF_BUILD_TESTS "Build the gtest suite" ON)
set(CODIFF_SANITIZE "" CACHE STRING
    "Sanitizers for every codiff target, e.g. address,undefined (tools/sanitize.sh)")
option(CODIFF_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; tools/fuzz.sh)" OFF)
if(CODIFF_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "CODIFF_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()

set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# The Python module (tools/python) links the project's static libraries into a shared object.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# Release by default: debug information makes every torch translation unit a third slower to
# compile and its object 30 times larger (-DCMAKE_BUILD_TYPE=RelWithDebInfo for a debugger).
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

# The one place that sets the language standard, warnings and instrumentation for every target of
# the project. Sanitizers: compile and link flags of every codiff target (third-party libraries stay
# uninstrumented; tests/sanitizers/ holds what that needs). Fuzzing adds coverage instrumentation.
function(codiff_target_defaults target)
  target_compile_features(${target} PUBLIC cxx_std_17)
  # Headers are included by their path from the checkout's root: "pipeline/bev_box.h".
  target_include_directories(${target} PUBLIC ${PROJECT_SOURCE_DIR})
  set_target_properties(${target} PROPERTIES CXX_EXTENSIONS OFF)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
  if(CODIFF_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(CODIFF_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=${CODIFF_SANITIZE} -fno-omit-frame-pointer
                                             -fno-sanitize-recover=undefined)
    target_link_options(${target} PRIVATE -fsanitize=${CODIFF_SANITIZE})
  endif()
  if(CODIFF_FUZZ)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
endfunction()

# A library whose files include torch compiles them as one translation unit: parsing torch's
# headers is most of each file's compile time (about 15 of 20 s), and a unity build parses them
# once per library. Its files keep file-local names distinct for that reason.
function(codiff_torch_unity target)
  set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
endfunction()

find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

# SUMO ships no CMake config; its libraries and headers sit in the system paths.
find_path(SUMO_INCLUDE_DIR libsumo/libsumo.h REQUIRED)
find_library(SUMO_LIBSUMO libsumocpp.so sumocpp REQUIRED)
find_library(SUMO_LIBTRACI libtracicpp.so tracicpp REQUIRED)

find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(Ceres REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
# libtorch (CPU) for the networks; GLOBAL so that every directory linking a library that speaks
# torch publicly (pipeline/fusion) sees its imported targets.
find_package(Torch REQUIRED GLOBAL)
# OpenMPI, for `codiff sweep` under mpirun (rank r runs jobs r, r + K, ...).
find_package(MPI REQUIRED COMPONENTS CXX)

add_subdirectory(sim)
add_subdirectory(lidar)
add_subdirectory(pipeline)
add_subdirectory(tools)

if(CODIFF_BUILD_TESTS OR CODIFF_FUZZ)
  enable_testing()
endif()
if(CODIFF_BUILD_TESTS)
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(CODIFF_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
