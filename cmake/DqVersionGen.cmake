# Script mode: writes DST from SRC with the current git commit; rewrites only on change.
execute_process(COMMAND git describe --always --dirty --tags
  WORKING_DIRECTORY ${SOURCE_DIR}
  OUTPUT_VARIABLE DQ_GIT_DESCRIBE OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT DQ_GIT_DESCRIBE)
  set(DQ_GIT_DESCRIBE "unknown")
endif()
configure_file(${SRC} ${DST}.new @ONLY)
file(COPY_FILE ${DST}.new ${DST} ONLY_IF_DIFFERENT)
