# dq_hw: the robot backends behind one interface (backend.h). The simulated backend drives the
# MuJoCo cell (lib/sim); real drivers plug in behind the same interface. The ROHand driver
# (rohand.h, libmodbus), the gForce glove (glove.h), their pseudo-terminal emulators and the rig file
# with its device check (rig.h), VR teleop (xr_teleop.h, xr_server.h, dead_man.h), the SpaceMouse
# (spacemouse.h, libspnav; arm_input.h puts both behind one input), the control thread's heartbeat
# (heartbeat.h) and hand-tracking retargeting
# (hand_retarget.h, NLopt), the arm (arm.h: an emulated arm) and cameras (camera.h: episode
# playback; RealSense through librealsense2 when CMake finds it — realsense_camera.cc, compiled
# only then), the Flexiv arm through the Flexiv RDK 1.x when CMake finds it (flexiv_arm.cc), and
# the real backend composing them (backend.h) are here.
add_library(dq_hw backend.cc sim_backend.cc rohand.cc rohand_emulator.cc modbus_rtu.cc glove.cc glove_emulator.cc rig.cc xr_teleop.cc xr_server.cc hand_retarget.cc dead_man.cc arm_input.cc
  spacemouse.cc spacemouse_emulator.cc
  arm.cc camera.cc real_backend.cc teleop_session.cc heartbeat.cc)
target_include_directories(dq_hw PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_hw PUBLIC dq_core dq_episode dq_sim PRIVATE dq::modbus dq::spnav Threads::Threads Boost::headers NLopt::nlopt)
if(realsense2_FOUND)
  target_sources(dq_hw PRIVATE realsense_camera.cc)
  target_link_libraries(dq_hw PRIVATE realsense2::realsense2)
  target_compile_definitions(dq_hw PRIVATE DQ_HAVE_REALSENSE=1)
endif()
if(DQ_FLEXIV_RDK)
  target_sources(dq_hw PRIVATE flexiv_arm.cc)
  target_link_libraries(dq_hw PRIVATE flexiv::flexiv_rdk)
  target_compile_definitions(dq_hw PRIVATE DQ_HAVE_FLEXIV_RDK=1)
endif()
