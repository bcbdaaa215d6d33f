dq_add_test(tensor tensor LIBS dq_tensor)
