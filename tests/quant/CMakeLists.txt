dq_add_test(quant rvq LIBS dq_trainers dq_quant)
dq_add_test(quant reindex LIBS dq_quant)
dq_add_test(quant cli LIBS dq_cli)
target_sources(test_quant_cli PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
