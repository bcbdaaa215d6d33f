dq_add_test(deploy ensemble LIBS dq_deploy)
dq_add_test(deploy safety LIBS dq_deploy)
dq_add_test(deploy protocol LIBS dq_deploy)
# (dq_trainers: the test trains tiny policies; dq_deploy itself does not link the trainer.)
dq_add_test(deploy policy_runner LIBS dq_deploy dq_trainers TIMEOUT 600 COST 70)
dq_add_test(deploy chunk_timing LIBS dq_deploy)
dq_add_test(deploy rollout LIBS dq_cli TIMEOUT 600)
target_sources(test_deploy_rollout PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
# Counting operator new / malloc replacements: the control loop allocates nothing per tick.
dq_add_test(deploy alloc LIBS dq_cli TIMEOUT 600)
target_sources(test_deploy_alloc PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
# Issue 10: eval's recordings / videos / plots, replay over a dataset, deploy and eval options; the replay evaluation.
foreach(t eval_outputs replay_dataset deploy_options replay trial_runner)
  dq_add_test(deploy ${t} LIBS dq_cli TIMEOUT 600)
  target_sources(test_deploy_${t} PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc
                 ${CMAKE_CURRENT_SOURCE_DIR}/tiny_run.cc)
endforeach()
# collect -> quantize -> reindex -> train -> deploy --replay reproduces the training episode.
dq_add_test(deploy train_replay LIBS dq_cli TIMEOUT 900 COST 245)
target_sources(test_deploy_train_replay PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
# Recorded demonstrations replayed through the deploy path complete their task.
dq_add_test(deploy oracle LIBS dq_cli TIMEOUT 600 COST 30)
target_sources(test_deploy_oracle PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
# dq eval under mpirun, as shards joined by --merge, and as one process: the same trial files.
dq_add_test(deploy eval_split LIBS dq_cli TIMEOUT 600 COST 22)
target_sources(test_deploy_eval_split PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc ${CMAKE_CURRENT_SOURCE_DIR}/tiny_run.cc)
target_compile_definitions(test_deploy_eval_split PRIVATE DQ_BIN="$<TARGET_FILE:dq>" DQ_MPIEXEC="${MPIEXEC_EXECUTABLE}")
add_dependencies(test_deploy_eval_split dq)
# The control loop on the real backend against emulated peers: a camera that goes silent stops the arm.
dq_add_test(deploy control_loop LIBS dq_deploy dq_hw)
