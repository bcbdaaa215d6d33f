dq_add_test(sim ik LIBS dq_sim)
