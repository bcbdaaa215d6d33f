if(TARGET dq_sim)
  dq_add_test(hw sim_backend LIBS dq_hw)
endif()
