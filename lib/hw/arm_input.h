// dq/hw: the arm's teleoperation input as the recording loop (teleop_session.h) sees it — the VR
// controller (xr_teleop.h, absolute poses with a pause clutch) or a SpaceMouse (spacemouse.h,
// velocity mode with the same clutch). Each control tick the input takes what its device sent,
// moves the TCP target, and says whether the arm is following (the frame's clutch), which buttons
// are held, and which of them start and end episodes:
//   VR controller  squeeze: pause; A: start, and end as a success; B: end as a failure
//   SpaceMouse     left button: pause; right button: start, and end as a success (no failure button:
//                  the terminal's n)
#pragma once
#include <cstdint>
#include <memory>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "hw/spacemouse.h"
#include "hw/xr_server.h"
#include "hw/xr_teleop.h"

namespace dq::hw {

class ArmInput {
 public:
  virtual ~ArmInput() = default;
  // The arm's TCP (base frame) when teleoperation starts: the first target.
  virtual void start(const Eigen::Vector3d& p, const Eigen::Matrix3d& R) = 0;
  // Takes the input that arrived since the last tick and updates the target for the tick at `now`
  // (xr_clock_s()); throws dq::Error(device, reason) once the input is lost (the caller stops the arm).
  virtual void tick(double now, double dt) = 0;
  virtual const Eigen::Vector3d& target_position() const = 0;
  virtual const Eigen::Matrix3d& target_rotation() const = 0;
  virtual bool following() const = 0;    // the arm follows the input (clutch 1)
  virtual uint32_t buttons() const = 0;  // bit i: button i held
  virtual int start_button() const = 0;    // starts an episode and ends it as a success
  virtual int failure_button() const = 0;  // ends it as a failure; -1: none
  virtual const XrFrame* xr_frame() const { return nullptr; }  // the newest controller frame (hand tracking)
  virtual std::string state() const = 0;   // following, paused, ... (status line)
  virtual std::string status() const = 0;  // the device's part of the status line
  virtual nlohmann::json describe() const = 0;  // recorded in meta.json extra.teleop
  virtual std::string start_hint() const = 0;   // "A", "the right button": for messages
};

std::unique_ptr<ArmInput> make_xr_arm_input(XrServer& xr, const XrTeleopConfig& cfg);
std::unique_ptr<ArmInput> make_spacemouse_arm_input(SpaceMouse& mouse, const SpaceMouseTeleopConfig& cfg);

}  // namespace dq::hw
