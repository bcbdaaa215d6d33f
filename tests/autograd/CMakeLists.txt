# The finite-difference gradient tests of every op, in one binary with the op-table check
# (gradients_test.cc: each op of autograd/op_list.h passed a grad_check; no op is unlisted).
dq_add_test(autograd gradients LIBS dq_autograd)
target_sources(test_autograd_gradients PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/elementwise_test.cc
               ${CMAKE_CURRENT_SOURCE_DIR}/shape_test.cc ${CMAKE_CURRENT_SOURCE_DIR}/nn_ops_test.cc)
dq_add_test(autograd tape LIBS dq_autograd)
