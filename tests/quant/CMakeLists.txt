dq_add_test(quant rvq LIBS dq_trainers dq_quant)
