dq_add_test(autograd elementwise LIBS dq_autograd)
dq_add_test(autograd shape LIBS dq_autograd)
dq_add_test(autograd nn_ops LIBS dq_autograd)
dq_add_test(autograd tape LIBS dq_autograd)
