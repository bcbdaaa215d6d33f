dq_add_test(hw sim_backend LIBS dq_hw)
dq_add_test(hw rohand LIBS dq_hw)
dq_add_test(hw glove LIBS dq_hw)
# The rig file and its device check against emulated peers.
dq_add_test(hw rig LIBS dq_hw)
# VR-controller teleoperation: frames, pause clutch, limits, stale/lost streams, the message parser.
dq_add_test(hw xr_teleop LIBS dq_hw)
# The WebXR teleop server against a scripted WebSocket client: origin, token, one client, limits.
dq_add_test(hw xr_server LIBS dq_hw)
target_link_libraries(test_hw_xr_server PRIVATE Boost::headers)
# The controller's hold-to-run trigger for deployment: the rule, and through the server.
dq_add_test(hw dead_man LIBS dq_hw)
target_link_libraries(test_hw_dead_man PRIVATE Boost::headers)
# The SpaceMouse through libspnav against the emulated spacenavd; velocity-mode teleop with its clutch.
dq_add_test(hw spacemouse LIBS dq_hw)
# Hand tracking -> ROHand joints (NLopt): the robot's own poses recovered, a human hand's curl, smoothing.
dq_add_test(hw hand_retarget LIBS dq_hw)
# The real backend's parts against emulated peers: emulated arm, playback cameras, an emulated ROHand.
dq_add_test(hw real_backend LIBS dq_hw)
# The WebXR page's own JavaScript in headless Chromium with a scripted navigator.xr (DevTools protocol).
dq_add_test(hw xr_page LIBS dq_hw)
target_link_libraries(test_hw_xr_page PRIVATE Boost::headers)
# The RealSense driver playing a recording made with librealsense's software device (only with librealsense2).
if(realsense2_FOUND)
  dq_add_test(hw realsense LIBS dq_hw)
  target_link_libraries(test_hw_realsense PRIVATE realsense2::realsense2)
endif()
