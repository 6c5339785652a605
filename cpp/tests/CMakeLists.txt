# Header hygiene (ctest): every header of cpp/include/raycam compiles alone (it includes what it
# uses) and all of them together (no duplicate definitions). Enabled with -DRAYCAM_BUILD_TESTS=ON;
# the objects are not part of the default build, the test builds them:
#   cmake -S . -B build/t -G Ninja -DRAYCAM_BUILD_TESTS=ON && ctest --test-dir build/t
# (the test runs `cmake --build`: CMAKE_BUILD_PARALLEL_LEVEL=1 keeps it to one job on a shared
# machine)
file(GLOB RAYCAM_HEADERS CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/cpp/include/raycam/*.h")
set(all_includes "")
set(check_sources "")
foreach(h IN LISTS RAYCAM_HEADERS)
  get_filename_component(name "${h}" NAME_WE)
  set(src "${CMAKE_CURRENT_BINARY_DIR}/alone_${name}.cc")
  file(WRITE "${src}.in" "#include \"raycam/${name}.h\"\n")
  configure_file("${src}.in" "${src}" COPYONLY)
  list(APPEND check_sources "${src}")
  string(APPEND all_includes "#include \"raycam/${name}.h\"\n")
endforeach()
# twice: include guards (#pragma once) hold
set(all_src "${CMAKE_CURRENT_BINARY_DIR}/all_headers.cc")
file(WRITE "${all_src}.in" "${all_includes}${all_includes}")
configure_file("${all_src}.in" "${all_src}" COPYONLY)
list(APPEND check_sources "${all_src}")

add_library(raycam_header_check OBJECT EXCLUDE_FROM_ALL ${check_sources})
target_include_directories(raycam_header_check PRIVATE "${PROJECT_SOURCE_DIR}/cpp/include")
target_link_libraries(raycam_header_check PRIVATE Eigen3::Eigen)
target_compile_definitions(raycam_header_check PRIVATE EIGEN_MPL2_ONLY)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # unoptimised: the check is about what compiles, not the code
  target_compile_options(raycam_header_check PRIVATE -O0 -Wall -Wextra -Werror
                         -Wno-unused-parameter)
endif()
add_test(NAME headers_compile_alone_and_together
         COMMAND "${CMAKE_COMMAND}" --build "${PROJECT_BINARY_DIR}" --target raycam_header_check)
