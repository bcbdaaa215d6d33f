// dq/sim: the teleoperation interface, as the paper's hybrid system offers it — a 6-DoF
// VR controller pose with a clutch (pause) button for the arm, and six calibrated glove
// channels for the hand. A human at the real rig and the scripted operator in simulation
// drive the robot through the same mapping.
#pragma once
#include <array>
#include <cstdint>

#include "sim/pose.h"
#include "sim/robot.h"

namespace dq::sim {

struct TeleopInput {
  Pose controller;      // controller pose in the operator's tracking frame
  bool clutch = false;  // arm teleoperation engaged (button held); false = paused
  uint32_t buttons = 0; // other buttons, bit mask
  // Glove channels after per-operator min/max calibration: 0 = open .. 1 = fully bent, in
  // the ROHand's joint order (thumb flexion, index, middle, ring, little, thumb rotation).
  std::array<double, kHandDof> glove{};
};

// Maps teleop input to robot commands. While engaged, the TCP target follows the
// controller's motion since engagement, applied to the TCP command at engagement
// (translation in the base frame, rotation as a base-frame delta). While paused the arm
// holds its command; on resume the controller's current pose becomes the new reference,
// so motion continues without a jump.
class TeleopMapper {
 public:
  // current_command: the arm's TCP command now (what it holds while paused).
  Pose arm_target(const TeleopInput& in, const Pose& current_command);
  std::array<double, kHandDof> hand_target(const TeleopInput& in) const;  // rad
  bool engaged() const { return engaged_; }
  const Pose& controller_reference() const { return ctrl_ref_; }
  const Pose& tcp_reference() const { return tcp_ref_; }

 private:
  bool engaged_ = false;
  Pose ctrl_ref_, tcp_ref_;
};

// Glove channel <-> hand joint angle through the hand's joint ranges.
double glove_to_rad(int joint, double channel);
double rad_to_glove(int joint, double rad);

}  // namespace dq::sim
