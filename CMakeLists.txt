cmake_minimum_required(VERSION 3.25)
project(dq VERSION 0.1.0 LANGUAGES C CXX)

# ---- build settings ---------------------------------------------------------
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(DQ_NATIVE "Compile with -march=native" ON)
option(DQ_BUILD_TESTS "Build the test suite" ON)
option(DQ_BUILD_BENCH "Build the benchmarks" ON)
# The libFuzzer build (scripts/fuzz.sh; docs/fuzzing.md): the libraries and tests/fuzz only.
option(DQ_FUZZ "Build only the libraries and the libFuzzer harnesses (tests/fuzz)" OFF)
if(DQ_NATIVE)
  add_compile_options(-march=native)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

# ---- dependencies (each names its Debian package when missing) -------------
include(cmake/DqDependencies.cmake)

# ---- version / build facts --------------------------------------------------
include(cmake/DqVersion.cmake)

# ---- one precompiled header for the libraries -------------------------------
include(cmake/DqPch.cmake)

# ---- the tree ---------------------------------------------------------------
# Every module folder defines a library target dq_<module>; see lib/CMakeLists.txt.
add_subdirectory(lib)
if(DQ_FUZZ)
  add_subdirectory(tests/fuzz)
  return()
endif()
add_subdirectory(trainers)
add_subdirectory(deploy)
add_subdirectory(cli)
dq_use_pch(dq_core dq_episode dq_tensor dq_autograd dq_nn dq_optim dq_quant dq_policy dq_sim dq_exports
           dq_trainers dq_deploy dq_cli)

if(DQ_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DQ_BUILD_BENCH)
  add_subdirectory(bench)
endif()
