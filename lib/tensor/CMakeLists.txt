add_library(dq_tensor tensor.cc)
target_include_directories(dq_tensor PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_tensor PUBLIC dq_core Eigen3::Eigen)
