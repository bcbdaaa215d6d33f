# The dq binary. Every cli/*.cc but main.cc is one subcommand (or the shared framework)
# and registers itself; they are compiled as an object library so that tests can run
# subcommands in-process (dq::cli::run) with the same registrations.
file(GLOB DQ_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(REMOVE_ITEM DQ_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cc)
add_library(dq_cli OBJECT ${DQ_CLI_SOURCES})
target_include_directories(dq_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_cli PUBLIC dq_core dq_episode dq_tensor dq_autograd dq_nn dq_optim dq_quant dq_perception
                      dq_policy dq_sim dq_hw dq_calib dq_trainers dq_deploy dq_exports dq_view CLI11::CLI11)

add_executable(dq main.cc)
target_link_libraries(dq PRIVATE dq_cli)
install(TARGETS dq RUNTIME DESTINATION bin)
