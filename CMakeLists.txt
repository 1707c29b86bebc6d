cmake_minimum_required(VERSION 3.25)
project(quadtune VERSION 0.1.0 DESCRIPTION "Quadrotor controller tuning and verification toolkit" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(QUADTUNE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(QUADTUNE_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)
option(QUADTUNE_PCH "Precompile the headers of the test files (tests/pch.h; build time only)" ON)
option(QUADTUNE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(QUADTUNE_BUILD_PYTHON "Build the Python module (import quadtune; pybind11), when pybind11 is found" ON)
# A unity build compiles each target's sources in batches of up to 8 per translation unit, so the
# heavy headers (Ceres, Eigen, CLI11, toml++) are parsed and their templates instantiated once per
# batch: a clean build takes about half the time (4 min 58 s -> 2 min 41 s on 2 cores, Release).
# The file-local names of a target's .cpp files must then be distinct (one declaration of each
# helper). OFF gives faster rebuilds after editing one file. The bytes are the same either way.
option(QUADTUNE_UNITY_BUILD "Compile each target's sources in batches (a faster clean build)" ON)
set(CMAKE_UNITY_BUILD ${QUADTUNE_UNITY_BUILD})

# No -ffast-math anywhere: results must be bit-reproducible and IEEE-conforming.
add_compile_options(-Wall -Wextra -Wpedantic -ffp-contract=off)  # no FMA contraction: same bytes on every x86-64
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  add_compile_options(-Wno-restrict)  # GCC 12 false positive inside std::string (GCC bug 105329)
endif()
if(QUADTUNE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  # Executables at fixed addresses: a PIE test binary of the sanitizer build carries ~900,000
  # relative relocations (the sanitizers' per-check data) that every process start applies and
  # pages in; without them a test process starts in 0.14 s instead of 0.21 s, and the suite starts
  # hundreds (ctest runs each case alone, and the end-to-end tests spawn the quadtune binary).
  add_compile_options(-fno-pie)
  add_link_options(-no-pie)
endif()

# The libraries that hold the hot loops (the simulator, the statistics' bootstrap): -O3 in
# Release, and -O2 in the sanitizer build, whose other code keeps the build type's -O1. The sanitizer pass runs the whole suite on instrumented code, so there the
# inner loops' optimisation decides most of the test time (clang's -O1 leaves Eigen and the random
# number generator as calls: reproduce --quick 82 s at -O1, 60 s at -O2), while the other layers
# decide most of the build time. Bytes do not depend on it: no -ffast-math, no FMA contraction.
function(quadtune_hot_library target)
  target_compile_options(${target} PRIVATE $<$<CONFIG:Release>:-O3>)
  if(QUADTUNE_SANITIZE)
    target_compile_options(${target} PRIVATE -O2)
  endif()
endfunction()

# The layers above the libraries (experiments/io, workflows, study, cli: reading, writing,
# formatting, the command line): -O1 in Release. Their run time is files and formatting, while
# at -O3 they took a third of the Release build's compile time; at -O1 they compile 30-40 % faster
# (cli 24 -> 16 s, study 25 -> 16 s, workflows 18 -> 12 s of CPU). The CSV reader that parses
# million-row logs keeps -O3 (experiments/io/CMakeLists.txt). Same bytes at any level (above).
function(quadtune_cold_library target)
  target_compile_options(${target} PRIVATE $<$<CONFIG:Release>:-O1>)
endfunction()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(xsimd 8 REQUIRED)                   # xsimd: SIMD batches for flights in lanes (sim/plant_lanes.h)
find_package(tomlplusplus 3 REQUIRED)
find_package(CLI11 2 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
find_package(FastCppCsvParser REQUIRED)
find_package(NLopt 2.7 REQUIRED)                 # NLopt::nlopt (C API; the C++ header nlopt.hpp wraps it inline)
find_package(Ceres 2 REQUIRED)                   # Ceres::ceres
find_package(Boost 1.74 REQUIRED)                # Boost::headers (Boost.Math distributions)
find_package(MPI COMPONENTS CXX)                 # optional: MPI::MPI_CXX for campaigns over several machines

# The Python module (experiments/python/, docs/python.md): optional, and not in the sanitizer build
# (an instrumented extension would need the sanitizer runtime preloaded into python). It is built
# for Debian's python3 (/usr/bin/python3, which python3-numpy and python3-pytest install into)
# unless -DPython_EXECUTABLE names another. A Python extension is a shared object, so every
# library it links is compiled as position-independent code; -fno-semantic-interposition keeps
# GCC inlining across the libraries' own functions as in a non-PIC build (same bytes either way).
set(QUADTUNE_WITH_PYTHON OFF)
if(QUADTUNE_BUILD_PYTHON AND NOT QUADTUNE_SANITIZE)
  if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python_EXECUTABLE /usr/bin/python3)
  endif()
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 2.6 CONFIG QUIET)
  if(pybind11_FOUND)
    set(QUADTUNE_WITH_PYTHON ON)
    set(CMAKE_POSITION_INDEPENDENT_CODE ON)
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      add_compile_options(-fno-semantic-interposition)
    endif()
  else()
    message(STATUS "pybind11 not found: the Python module is not built (Debian: pybind11-dev python3-dev)")
  endif()
endif()

# The git commit recorded in every manifest is read at build time: cmake/version.cmake.

# Layers, each depending only on those above it in this list:
#   sim/           quadtune_sim           the simulator core and the key registry (no I/O)
#   tuning/        quadtune_tuning        objective, searches (NLopt, Ceres), model fitting
#   verification/  quadtune_verification  Monte Carlo campaigns and statistics
#   experiments/   quadtune_experiments   experiment files (TOML), flight logs, result writers
#   experiments/cli quadtune_cli, quadtune the commands and the binary
add_subdirectory(sim)
add_subdirectory(tuning)
add_subdirectory(verification)
add_subdirectory(experiments)

if(QUADTUNE_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(QUADTUNE_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
