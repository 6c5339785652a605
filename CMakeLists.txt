cmake_minimum_required(VERSION 3.21...3.31)  # 3.21: file(COPY_FILE ... ONLY_IF_DIFFERENT)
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
# pip builds in a new isolated environment each time, so the paths of Eigen and nanobind (and the
# times of their freshly unpacked files) change from one install to the next, and every object
# would be recompiled. Compile from copies at a fixed place in the build folder instead, each
# file rewritten only when its content changed: a second install (the README's test command
# after its first) then reuses the objects.
set(RAYCAM_DEPS "${CMAKE_BINARY_DIR}/deps")
function(raycam_mirror src dst)
  file(GLOB_RECURSE files RELATIVE "${src}" "${src}/*")
  foreach(f IN LISTS files)
    if(NOT f MATCHES "__pycache__")
      get_filename_component(dir "${dst}/${f}" DIRECTORY)
      file(MAKE_DIRECTORY "${dir}")
      file(COPY_FILE "${src}/${f}" "${dst}/${f}" ONLY_IF_DIFFERENT)
    endif()
  endforeach()
endfunction()
if(RAYCAM_CMEEL_PREFIX)
  list(APPEND CMAKE_PREFIX_PATH "${RAYCAM_CMEEL_PREFIX}")
endif()
if(RAYCAM_CMEEL_PREFIX AND EXISTS "${RAYCAM_CMEEL_PREFIX}/include/eigen3/Eigen")
  raycam_mirror("${RAYCAM_CMEEL_PREFIX}/include/eigen3/Eigen" "${RAYCAM_DEPS}/eigen3/Eigen")
  raycam_mirror("${RAYCAM_CMEEL_PREFIX}/include/eigen3/unsupported" "${RAYCAM_DEPS}/eigen3/unsupported")
  add_library(raycam_eigen INTERFACE)
  target_include_directories(raycam_eigen SYSTEM INTERFACE "${RAYCAM_DEPS}/eigen3")
  set(RAYCAM_EIGEN raycam_eigen)
else()
  find_package(Eigen3 3.3 CONFIG REQUIRED)
  set(RAYCAM_EIGEN Eigen3::Eigen)
endif()

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE RAYCAM_NANOBIND_CMAKE OUTPUT_STRIP_TRAILING_WHITESPACE)
get_filename_component(RAYCAM_NANOBIND_PKG "${RAYCAM_NANOBIND_CMAKE}" DIRECTORY)
raycam_mirror("${RAYCAM_NANOBIND_PKG}" "${RAYCAM_DEPS}/nanobind")
find_package(nanobind CONFIG REQUIRED PATHS "${RAYCAM_DEPS}/nanobind/cmake" NO_DEFAULT_PATH)

# One binding file per area (cpp/bindings/<area>.cc defines bind_<area>), one kernel per header.
file(GLOB RAYCAM_BINDINGS CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cpp/bindings/*.cc")
file(GLOB RAYCAM_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/*.cc")
nanobind_add_module(_core NB_STATIC ${RAYCAM_BINDINGS} ${RAYCAM_SOURCES})
target_include_directories(_core PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/cpp/include")
target_link_libraries(_core PRIVATE ${RAYCAM_EIGEN})
target_compile_definitions(_core PRIVATE EIGEN_MPL2_ONLY)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(_core PRIVATE -O3 -Wall -Wextra -Wno-unused-parameter)
endif()

install(TARGETS _core LIBRARY DESTINATION raycam)

option(RAYCAM_BUILD_TESTS "ctest: every header compiles alone and together (cpp/tests)" OFF)
if(RAYCAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(cpp/tests)
endif()
