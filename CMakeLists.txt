cmake_minimum_required(VERSION 3.18...3.31)
project(raycam LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

# Eigen comes from the cmeel-eigen wheel: its files live in a folder `cmeel.prefix` on the build
# interpreter's sys.path (also under pip's build isolation), so no system package is needed.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import os, sys; print(next((os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isdir(os.path.join(p, 'cmeel.prefix'))), ''))"
  OUTPUT_VARIABLE RAYCAM_CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
if(RAYCAM_CMEEL_PREFIX)
  list(APPEND CMAKE_PREFIX_PATH "${RAYCAM_CMEEL_PREFIX}")
endif()
find_package(Eigen3 3.3 CONFIG REQUIRED)

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(nanobind CONFIG REQUIRED)

# One binding file per area (cpp/bindings/<area>.cc defines bind_<area>), one kernel per header.
file(GLOB RAYCAM_BINDINGS CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cpp/bindings/*.cc")
file(GLOB RAYCAM_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/*.cc")
# The longest compiles first (issue 14): on a fresh build ninja has no timings and starts the
# files in the order given here, and the build waits for the last file to finish, so the two
# cores stay busy to the end when the long ones are not left for last (CPU per file:
# benchmarks/RESULTS.md "w-install2"; a file named here that no longer exists is skipped).
set(RAYCAM_LONGEST_FIRST bindings/bundle src/relpose_5pt src/eigen_instances src/relative_pose
    bindings/relpose src/gen_relpose_17pt bindings/pose src/gp3p)
set(RAYCAM_FILES ${RAYCAM_SOURCES} ${RAYCAM_BINDINGS})
set(RAYCAM_ORDERED "")
foreach(name IN LISTS RAYCAM_LONGEST_FIRST)
  set(file "${CMAKE_CURRENT_SOURCE_DIR}/cpp/${name}.cc")
  if(file IN_LIST RAYCAM_FILES)
    list(APPEND RAYCAM_ORDERED "${file}")
    list(REMOVE_ITEM RAYCAM_FILES "${file}")
  endif()
endforeach()
nanobind_add_module(_core NB_STATIC ${RAYCAM_ORDERED} ${RAYCAM_FILES})
# nanobind's own library from its one combined source (nb_combined.cpp includes the others)
# instead of eleven files that each parse Python's and nanobind's headers again (issue 14:
# 14.8 -> 6.4 s of CPU).
if(TARGET nanobind-static AND EXISTS "${NB_DIR}/src/nb_combined.cpp")
  set_property(TARGET nanobind-static PROPERTY SOURCES "${NB_DIR}/src/nb_combined.cpp")
endif()
target_include_directories(_core PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/cpp/include")
target_link_libraries(_core PRIVATE Eigen3::Eigen)
target_compile_definitions(_core PRIVATE EIGEN_MPL2_ONLY)
# One precompiled header of what nearly every file includes (issue 14: parsing Eigen and
# nanobind took ~1.3 s of CPU per file, ~17 files); -DRAYCAM_PCH=OFF compiles without it.
option(RAYCAM_PCH "precompile the Eigen and nanobind headers" ON)
if(RAYCAM_PCH)
  target_precompile_headers(_core PRIVATE
    <nanobind/nanobind.h> <nanobind/ndarray.h> <nanobind/stl/pair.h> <nanobind/stl/tuple.h>
    <nanobind/stl/vector.h> <Eigen/Dense> <algorithm> <array> <cmath> <cstdint> <limits>
    <stdexcept> <vector>)
endif()
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(_core PRIVATE -O3 -Wall -Wextra -Wno-unused-parameter)
endif()

install(TARGETS _core LIBRARY DESTINATION raycam)

option(RAYCAM_BUILD_TESTS "ctest: every header compiles alone and together (cpp/tests)" OFF)
if(RAYCAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(cpp/tests)
endif()
