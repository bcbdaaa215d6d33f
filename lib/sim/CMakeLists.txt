# dq_sim: the simulated robot cell (MuJoCo 2.2), tasks, virtual RGB-D cameras, scripted operator.
file(GLOB DQ_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/internal/*.cc)
# The built-in tasks' mesh and task files, compiled in (lib/sim/assets/embed.cmake).
file(GLOB DQ_SIM_ASSETS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/assets/*.obj ${CMAKE_CURRENT_SOURCE_DIR}/assets/*.yaml)
set(DQ_SIM_ASSETS_CC ${CMAKE_BINARY_DIR}/generated/sim_assets.cc)
add_custom_command(OUTPUT ${DQ_SIM_ASSETS_CC}
                   COMMAND ${CMAKE_COMMAND} -DOUT=${DQ_SIM_ASSETS_CC} "-DFILES=${DQ_SIM_ASSETS}"
                           -P ${CMAKE_CURRENT_SOURCE_DIR}/assets/embed.cmake
                   DEPENDS ${DQ_SIM_ASSETS} ${CMAKE_CURRENT_SOURCE_DIR}/assets/embed.cmake
                   COMMENT "Embedding lib/sim/assets" VERBATIM)
add_library(dq_sim ${DQ_SIM_SOURCES} ${DQ_SIM_ASSETS_CC})
target_include_directories(dq_sim PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_sim PUBLIC dq_core dq_episode dq::mujoco Eigen3::Eigen ${OpenCV_LIBS}
                      PRIVATE OpenGL::EGL OpenGL::OpenGL assimp::assimp)
target_include_directories(dq_sim PUBLIC ${OpenCV_INCLUDE_DIRS})
