dq_add_test(core hash LIBS dq_core)
