# dq_hw: the robot backends behind one interface (backend.h). The simulated backend drives the
# MuJoCo cell (lib/sim); real drivers (Flexiv RDK arm, ROHand over Modbus, RealSense) plug in
# behind the same interface.
add_library(dq_hw backend.cc sim_backend.cc)
target_include_directories(dq_hw PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_hw PUBLIC dq_core dq_episode dq_sim)
