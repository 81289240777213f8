cmake_minimum_required(VERSION 3.25)
project(fpc VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)  # static module libraries also go into the HDF5 module
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

# pip install . (pyproject.toml, scikit-build-core sets SKBUILD) builds the libraries, the CLI and
# the Python module for the python running pip, and installs them as one package; no tests or
# benchmarks there. scripts/setup.sh builds them only with --all (the main job needs
# neither).
if(SKBUILD)
  set(FPC_BUILD_TESTS OFF)
else()
  option(FPC_BUILD_TESTS "build the tests and benchmarks" ON)
endif()

# Every dependency of docs/design.md is probed here, so a missing Debian package fails at
# configure time with its name instead of deep inside a build.
include(cmake/probes.cmake)

add_compile_options(-Wall -Wextra -Wpedantic)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  # GCC 12 reports false -Wrestrict overlaps in std::string concatenation at -O3 (GCC PR 105329).
  add_compile_options(-Wno-restrict)
endif()

# -DFPC_SANITIZE=address,undefined: the whole project (and its tests) under ASan + UBSan, in its own
# build directory (scripts/sanitize.sh); libtorch is loaded uninstrumented, at run time.
set(FPC_SANITIZE "" CACHE STRING "sanitizers to build with (e.g. address,undefined)")
if(FPC_SANITIZE)
  add_compile_options(-fsanitize=${FPC_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=${FPC_SANITIZE})
endif()


add_subdirectory(src)
if(FPC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(bench)
endif()
