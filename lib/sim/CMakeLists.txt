# dq_sim: the simulated robot cell (MuJoCo 2.2), tasks, virtual RGB-D cameras, scripted operator.
file(GLOB DQ_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/internal/*.cc)
add_library(dq_sim ${DQ_SIM_SOURCES})
target_include_directories(dq_sim PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_sim PUBLIC dq_core dq_episode dq::mujoco Eigen3::Eigen ${OpenCV_LIBS}
                      PRIVATE OpenGL::EGL OpenGL::OpenGL assimp::assimp)
target_include_directories(dq_sim PUBLIC ${OpenCV_INCLUDE_DIRS})
