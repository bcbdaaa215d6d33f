dq_add_test(trainers policy_data LIBS dq_trainers)
dq_add_test(trainers train LIBS dq_trainers)
