add_library(dq_autograd var.cc profile.cc ops_elementwise.cc ops_shape.cc ops_nn.cc half.cc gradcheck.cc)
target_include_directories(dq_autograd PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_autograd PUBLIC dq_tensor dq_core)
