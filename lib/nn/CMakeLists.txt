add_library(dq_nn module.cc layers.cc checkpoint.cc)
target_include_directories(dq_nn PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_nn PUBLIC dq_autograd dq_episode)
