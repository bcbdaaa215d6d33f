# Training loops and their data loading: the quantizer trainer and the policy trainer (with
# MPI data parallelism over lib/core/comm.h).
# The built-in training configurations are compiled in (trainers/configs/*.yaml).
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/configs/small.yaml DQ_CFG_SMALL)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/configs/default.yaml DQ_CFG_DEFAULT)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/configs/sim.yaml DQ_CFG_SIM)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/configs.cc.in ${CMAKE_CURRENT_BINARY_DIR}/configs.cc @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS configs/small.yaml configs/default.yaml configs/sim.yaml)
add_library(dq_trainers train_config.cc hand_data.cc quantizer_trainer.cc quantize.cc reindex.cc plots.cc policy_data.cc policy_trainer.cc
            ${CMAKE_CURRENT_BINARY_DIR}/configs.cc)
target_include_directories(dq_trainers PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_trainers PUBLIC dq_quant dq_optim dq_nn dq_episode dq_core dq_perception dq_policy)
