dq_add_test(optim optim LIBS dq_optim)
