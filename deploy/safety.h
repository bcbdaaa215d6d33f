// deploy: the safety filter between the policy and the arm. Every TCP target is
//   1. refused if it is not finite (dq::Error: the control loop stops the arm),
//   2. clipped into a box in the base frame (shrunk by a margin),
//   3. limited in translation and rotation from the last command: max_speed (m/s) and
//      max_angular_speed (rad/s) over one control period, so the arm's speed does not depend on
//      the control rate,
//   4. split into rotation sub-steps of at most max_rot_step (π/16 by default), sent in order.
// Comparisons are written so that a NaN fails them (`!(x <= limit)`). No allocation per call.
#pragma once
#include <array>

#include <Eigen/Core>

#include "deploy/tcp_pose.h"

namespace dq::deploy {

struct SafetyConfig {
  Eigen::Vector3d box_min{0.2, -0.4, 0.0}, box_max{0.8, 0.4, 0.4};  // metres, base frame
  double margin = 0.002;
  // The defaults are the per-tick limits the filter had at 10 Hz (0.05 m, 0.5 rad per tick); a
  // rig's safety: section gives its own (rig.h: 0.25 m/s, 1.8 rad/s unless it says otherwise).
  double max_speed = 0.5;           // m/s
  double max_angular_speed = 5.0;   // rad/s
  double max_rot_step = M_PI / 16;  // radians per sub-step sent to the arm
};

struct SafetyResult {
  static constexpr int kMaxSteps = 32;
  std::array<TcpPose, kMaxSteps> steps;  // poses to send, in order
  int n = 0;
  bool clipped = false;       // target was outside the box
  bool rate_limited = false;  // target was farther than one tick allows
};

class SafetyFilter {
 public:
  // control_hz: the rate filter() is called at (one call per control period).
  explicit SafetyFilter(const SafetyConfig& cfg = {}, double control_hz = 10);
  // The pose the arm is at / was last commanded to; must be set before the first filter().
  void reset(const TcpPose& current);
  const TcpPose& last() const { return last_; }
  // Filters a target and advances the last command to the final sub-step. Throws dq::Error for a
  // target with a non-finite value (nothing is produced; the last command stays).
  void filter(const TcpPose& target, SafetyResult* out);
  const SafetyConfig& config() const { return cfg_; }
  double max_translation_per_tick() const { return max_step_; }
  double max_rotation_per_tick() const { return max_rot_; }

 private:
  SafetyConfig cfg_;
  double max_step_ = 0, max_rot_ = 0;  // per control period
  TcpPose last_;
  bool has_last_ = false;
};

}  // namespace dq::deploy
