// dq/hw: arm teleoperation from a VR controller (the paper's teleoperation, §III-A, with its pause
// button): the controller's pose messages -> a TCP target for the arm, each control tick.
//
// The message the WebXR page sends each XR frame (schema "dq.xr", version 1; JSON, at most
// max_bytes):
//   {"v": 1, "t": 12.345,                              page clock, seconds
//    "pose": [x, y, z, qx, qy, qz, qw],                the right controller's grip space in the XR
//                                                      reference space: right-handed, +Y up, -Z forward, metres
//    "buttons": [{"pressed": true, "value": 1.0}, ...], the xr-standard gamepad buttons (0 trigger,
//    "axes": [0.0, 0.0, ...],                          1 squeeze, 3 thumbstick, 4 A, 5 B) and axes
//    "hand": {"handedness": "right",                   optional, with hand tracking: the tracked hand's
//             "joints": [[x, y, z], ...]}}             25 XRHand joint positions (hand_retarget.h order)
// parse_xr_message() refuses anything else with a one-line reason: oversized, not JSON, another
// version, a missing or non-finite pose, a position or hand joint farther than kXrMaxPosition
// (100 m) from the reference space's origin or another number above 1e6 in magnitude (values that
// would overflow once rotated and scaled), a quaternion far from unit length.
//
// XrTeleop turns frames into targets:
//   - the XR frame is rotated into the robot base by a fixed rotation (default: XR -Z forward ->
//     base +x, XR +X right -> base -y, XR +Y up -> base +z);
//   - motion is relative: the target is the arm's reference pose plus `scale` x the controller's
//     displacement from its reference pose (rotation: the controller's relative rotation applied
//     to the arm's reference orientation, in the base frame);
//   - pause (the paper's clutch): while the pause button is held the target holds; on release the
//     controller's current pose becomes the new reference and the held target the arm's, so the arm
//     does not jump — the operator re-positions their hand while paused;
//   - each tick the target moves at most max_speed / max_angular_speed x dt from the last one, and
//     its position is clamped to the workspace box; a frame whose target is not finite is not
//     followed (the target holds; rejected() counts them) — the comparisons are NaN-safe;
//   - a stream without a frame for stale_s holds the target (and re-references when frames return,
//     as after a pause); without one for lost_s the state becomes kLost and stays so until reset():
//     the caller stops the arm safely (hw::Backend::safe_stop).
// Not thread-safe: one thread (the control loop) calls on_frame() with the frames received since
// the last tick and update() once per tick.
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hw/hand_retarget.h"

namespace dq::hw {

struct XrFrame {
  double t = 0;                                              // page clock (s)
  Eigen::Vector3d p = Eigen::Vector3d::Zero();               // XR reference space, metres
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  std::vector<bool> pressed;
  std::vector<double> values, axes;
  std::optional<XrHand> hand;  // with hand tracking (HandRetargeter turns it into ROHand joints)
  bool button(int i) const { return i >= 0 && i < static_cast<int>(pressed.size()) && pressed[i]; }
};

// Throws dq::Error("xr message", reason).
XrFrame parse_xr_message(const std::string& text, size_t max_bytes = 4096);

struct XrTeleopConfig {
  Eigen::Matrix3d base_R_xr = (Eigen::Matrix3d() << 0, 0, -1, -1, 0, 0, 0, 1, 0).finished();
  double scale = 1.0;
  int pause_button = 1;  // xr-standard squeeze (grip)
  double max_speed = 0.25;          // m/s
  double max_angular_speed = 1.8;   // rad/s
  Eigen::Vector3d box_min{0.25, -0.45, 0.02}, box_max{0.85, 0.45, 0.60};  // base frame, metres
  double stale_s = 0.1;
  double lost_s = 0.5;
};

class XrTeleop {
 public:
  enum class State { kWaiting, kFollowing, kPaused, kStale, kLost };

  // `p`, `R`: the arm's TCP (base frame) when teleoperation starts: the first target.
  XrTeleop(const XrTeleopConfig& cfg, const Eigen::Vector3d& p, const Eigen::Matrix3d& R);

  // A frame received at `now` (the control loop's clock, seconds).
  void on_frame(const XrFrame& f, double now);
  // The target for the tick at `now`; dt is the time since the previous update.
  void update(double now, double dt);

  State state() const { return state_; }
  const Eigen::Vector3d& target_position() const { return p_; }
  const Eigen::Matrix3d& target_rotation() const { return R_; }
  bool clipped() const { return clipped_; }  // the last update hit the workspace box
  int64_t rejected() const { return rejected_; }  // updates whose target was not finite (held)
  // After kLost (the arm was stopped): start again from the arm's pose.
  void reset(const Eigen::Vector3d& p, const Eigen::Matrix3d& R);

 private:
  void rereference();
  XrTeleopConfig cfg_;
  State state_ = State::kWaiting;
  Eigen::Vector3d p_, ref_p_;        // target; arm reference
  Eigen::Matrix3d R_, ref_R_;
  Eigen::Vector3d ctl_ref_p_ = Eigen::Vector3d::Zero();   // controller reference (base frame)
  Eigen::Matrix3d ctl_ref_R_ = Eigen::Matrix3d::Identity();
  std::optional<XrFrame> last_;
  double last_time_ = 0;
  bool need_ref_ = true;
  bool clipped_ = false;
  int64_t rejected_ = 0;
};

const char* xr_state_name(XrTeleop::State s);

}  // namespace dq::hw
