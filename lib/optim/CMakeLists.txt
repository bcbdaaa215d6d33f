add_library(dq_optim optim.cc)
target_include_directories(dq_optim PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_optim PUBLIC dq_autograd)
