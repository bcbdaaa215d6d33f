dq_add_test(hw sim_backend LIBS dq_hw)
dq_add_test(hw rohand LIBS dq_hw)
dq_add_test(hw glove LIBS dq_hw)
# The rig file and its device check against emulated peers, and `dq rig check` (run_dq).
dq_add_test(hw rig LIBS dq_hw dq_cli)
target_sources(test_hw_rig PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
