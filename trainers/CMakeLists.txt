# Training loops and their data loading (quantizer now; the policy trainer later).
add_library(dq_trainers hand_data.cc quantizer_trainer.cc plots.cc policy_data.cc)
target_include_directories(dq_trainers PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_trainers PUBLIC dq_quant dq_optim dq_nn dq_episode dq_core dq_perception)
