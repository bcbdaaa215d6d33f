dq_add_test(trainers policy_data LIBS dq_trainers)
