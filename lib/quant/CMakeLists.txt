add_library(dq_quant rvq.cc kmeans.cc pca.cc reindex.cc)
target_include_directories(dq_quant PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_quant PUBLIC dq_nn dq_optim dq_episode)
