# Build facts baked into the binary for `dq --version` and provenance records. The commit is
# re-read on every build (cmake/DqVersionGen.cmake), so provenance never names a stale one.
string(TOUPPER "${CMAKE_BUILD_TYPE}" _bt)
set(DQ_BUILD_FLAGS "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${_bt}}")
if(DQ_NATIVE)
  set(DQ_BUILD_FLAGS "${DQ_BUILD_FLAGS} -march=native")
endif()
set(DQ_VERSION_CC ${CMAKE_BINARY_DIR}/generated/version.cc)
add_custom_target(dq_version_gen
  COMMAND ${CMAKE_COMMAND}
          -DSRC=${CMAKE_SOURCE_DIR}/lib/core/version.cc.in -DDST=${DQ_VERSION_CC}
          -DSOURCE_DIR=${CMAKE_SOURCE_DIR}
          -DPROJECT_VERSION=${PROJECT_VERSION}
          -DCMAKE_CXX_COMPILER_ID=${CMAKE_CXX_COMPILER_ID}
          -DCMAKE_CXX_COMPILER_VERSION=${CMAKE_CXX_COMPILER_VERSION}
          -DCMAKE_BUILD_TYPE=${CMAKE_BUILD_TYPE}
          "-DDQ_BUILD_FLAGS=${DQ_BUILD_FLAGS}"
          -P ${CMAKE_SOURCE_DIR}/cmake/DqVersionGen.cmake
  BYPRODUCTS ${DQ_VERSION_CC}
  COMMENT "dq version facts")
