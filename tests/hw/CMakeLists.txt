dq_add_test(hw sim_backend LIBS dq_hw)
