# dq_deploy: the control loop's parts (temporal ensembling, safety filter), evaluation
# protocols, their trials (videos through dq_exports) and result tables, the replay evaluation.
# Every .cc here is part of it.
file(GLOB DQ_DEPLOY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc ${CMAKE_CURRENT_SOURCE_DIR}/internal/*.cc)
add_library(dq_deploy ${DQ_DEPLOY_SOURCES})
target_include_directories(dq_deploy PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/lib)
# (Not dq_trainers: the policy's contract with training is lib/policy/codec.h.)
target_link_libraries(dq_deploy PUBLIC dq_core dq_episode dq_policy dq_perception dq_quant dq_sim dq_hw dq_exports yaml-cpp)
