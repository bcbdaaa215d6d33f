# Objects from mesh files (assimp) as MuJoCo mesh assets.
dq_add_test(sim mesh LIBS dq_sim COST 33)
dq_add_test(sim ik LIBS dq_sim)
dq_add_test(sim task LIBS dq_sim)
# Tasks from YAML files (objects, meshes, joints, phase conditions).
dq_add_test(sim task_file LIBS dq_sim)
dq_add_test(sim camera LIBS dq_sim)
dq_add_test(sim operator LIBS dq_sim COST 110)
dq_add_test(sim collect LIBS dq_sim dq_cli)
target_sources(test_sim_collect PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
