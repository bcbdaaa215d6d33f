# The dq binary. Every cli/*.cc but main.cc is one subcommand (or the shared framework)
# and registers itself; they are compiled as an object library so that tests can run
# subcommands in-process (dq::cli::run) with the same registrations.
file(GLOB DQ_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(REMOVE_ITEM DQ_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cc)
# Development aid: leave subcommand files out of this build, e.g. -DDQ_SKIP_CLI="collect;train".
set(DQ_SKIP_CLI "" CACHE STRING "Subcommand files (basenames) to leave out of this build")
foreach(c ${DQ_SKIP_CLI})
  list(REMOVE_ITEM DQ_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/${c}.cc)
endforeach()
add_library(dq_cli OBJECT ${DQ_CLI_SOURCES})
target_include_directories(dq_cli PUBLIC ${PROJECT_SOURCE_DIR})
# Every library module the subcommands use; modules that do not exist yet are skipped.
set(DQ_CLI_LIBS dq_core dq_episode)
foreach(t dq_tensor dq_autograd dq_nn dq_optim dq_quant dq_perception dq_policy dq_sim dq_hw
          dq_trainers dq_deploy)
  if(TARGET ${t})
    list(APPEND DQ_CLI_LIBS ${t})
  endif()
endforeach()
target_link_libraries(dq_cli PUBLIC ${DQ_CLI_LIBS} CLI11::CLI11)

add_executable(dq main.cc)
target_link_libraries(dq PRIVATE dq_cli)
install(TARGETS dq RUNTIME DESTINATION bin)
