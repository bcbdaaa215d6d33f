dq_add_test(cli data_commands LIBS dq_cli)
target_sources(test_cli_data_commands PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
dq_add_test(cli conventions LIBS dq_cli)
target_sources(test_cli_conventions PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
