dq_add_test(nn layers LIBS dq_nn)
dq_add_test(nn safetensors LIBS dq_nn dq_episode)
target_compile_definitions(test_nn_safetensors PRIVATE DQ_PYTHON="${Python3_EXECUTABLE}")
