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

# pip's build isolation installs nanobind and cmeel-eigen into a new temporary folder on every
# `pip install`, so their paths (on the compile command lines) and their files' timestamps
# change each time and ninja would rebuild everything in the persistent build-dir. Compile
# against a copy in a stable folder of the build tree instead; a file is rewritten only when its
# content differs (configure_file), so a second install with the same versions recompiles nothing.
function(raycam_stable_copy src dst)
  file(GLOB_RECURSE files RELATIVE "${src}" "${src}/*")
  foreach(f IN LISTS files)
    if(NOT f MATCHES "__pycache__")
      configure_file("${src}/${f}" "${dst}/${f}" COPYONLY)
    endif()
  endforeach()
endfunction()
set(RAYCAM_DEPS_DIR "${CMAKE_CURRENT_BINARY_DIR}/stable-deps")

if(RAYCAM_CMEEL_PREFIX)
  raycam_stable_copy("${RAYCAM_CMEEL_PREFIX}/include/eigen3" "${RAYCAM_DEPS_DIR}/eigen/include/eigen3")
  raycam_stable_copy("${RAYCAM_CMEEL_PREFIX}/share/eigen3" "${RAYCAM_DEPS_DIR}/eigen/share/eigen3")
  set(Eigen3_DIR "${RAYCAM_DEPS_DIR}/eigen/share/eigen3/cmake" CACHE PATH "Eigen3 (stable copy)" FORCE)
endif()
find_package(Eigen3 3.3 CONFIG REQUIRED)

execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import nanobind, os; print(os.path.dirname(nanobind.__file__))"
  OUTPUT_VARIABLE RAYCAM_NANOBIND_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
raycam_stable_copy("${RAYCAM_NANOBIND_DIR}" "${RAYCAM_DEPS_DIR}/nanobind")
set(nanobind_DIR "${RAYCAM_DEPS_DIR}/nanobind/cmake" CACHE PATH "nanobind (stable copy)" FORCE)
find_package(nanobind CONFIG REQUIRED)

# One binding file per area (cpp/bindings/<area>.cc defines bind_<area>), one kernel per header.
file(GLOB RAYCAM_BINDINGS CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cpp/bindings/*.cc")
file(GLOB RAYCAM_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/*.cc")
nanobind_add_module(_core NB_STATIC ${RAYCAM_BINDINGS} ${RAYCAM_SOURCES})
target_include_directories(_core PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/cpp/include")
target_link_libraries(_core PRIVATE Eigen3::Eigen)
target_compile_definitions(_core PRIVATE EIGEN_MPL2_ONLY)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(_core PRIVATE -O3 -Wall -Wextra -Wno-unused-parameter)
endif()

install(TARGETS _core LIBRARY DESTINATION raycam)
