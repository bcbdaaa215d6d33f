dq_add_test(cli data_commands LIBS dq_cli)
target_sources(test_cli_data_commands PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
dq_add_test(cli conventions LIBS dq_cli)
target_sources(test_cli_conventions PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
dq_add_test(cli rig_check LIBS dq_cli dq_hw)
target_sources(test_cli_rig_check PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
# dq deploy --rig on a real-backend rig against emulated peers (the shipped policy, playback cameras).
dq_add_test(cli rig_deploy LIBS dq_cli dq_hw)
target_link_libraries(test_cli_rig_deploy PRIVATE Boost::headers)
target_sources(test_cli_rig_deploy PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
# dq collect --rig on a real-backend rig: a scripted controller, emulated glove, ROHand and arm.
dq_add_test(cli rig_collect LIBS dq_cli dq_hw COST 33)
target_sources(test_cli_rig_collect PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
target_link_libraries(test_cli_rig_collect PRIVATE Boost::headers)
# dq eval --rig on a real-backend rig: operator-scored trials (scripted stdin), resume.
dq_add_test(cli rig_eval LIBS dq_cli dq_hw)
target_sources(test_cli_rig_eval PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
# dq seal on an older run folder; dq export refusing an unsealed or changed run.json.
dq_add_test(cli seal LIBS dq_cli)
target_sources(test_cli_seal PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
# The rig's fault-injection suite (issue 29): prints the outcome table ($DQ_FAULT_TABLE: also a file).
dq_add_test(cli rig_faults LIBS dq_cli dq_hw COST 60)
target_sources(test_cli_rig_faults PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
target_link_libraries(test_cli_rig_faults PRIVATE Boost::headers ${CMAKE_DL_LIBS})
