# Build facts baked into the binary for `dq --version` and for provenance records.
execute_process(COMMAND git describe --always --dirty --tags
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
  OUTPUT_VARIABLE DQ_GIT_DESCRIBE OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT DQ_GIT_DESCRIBE)
  set(DQ_GIT_DESCRIBE "unknown")
endif()
string(TOUPPER "${CMAKE_BUILD_TYPE}" _bt)
set(DQ_BUILD_FLAGS "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${_bt}}")
if(DQ_NATIVE)
  set(DQ_BUILD_FLAGS "${DQ_BUILD_FLAGS} -march=native")
endif()
configure_file(${CMAKE_SOURCE_DIR}/lib/core/version.cc.in
               ${CMAKE_BINARY_DIR}/generated/version.cc @ONLY)
