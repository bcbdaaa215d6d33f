dq_add_test(calib math LIBS dq_calib)
dq_add_test(calib solve LIBS dq_calib TIMEOUT 600)
dq_add_test(calib cli LIBS dq_calib dq_cli)
target_sources(test_calib_cli PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
