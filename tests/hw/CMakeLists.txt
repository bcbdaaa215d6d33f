dq_add_test(hw sim_backend LIBS dq_hw)
dq_add_test(hw rohand LIBS dq_hw)
dq_add_test(hw glove LIBS dq_hw)
