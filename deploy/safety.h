// deploy: the safety filter between the policy and the arm. Every TCP target is
//   1. clipped into a box in the base frame (shrunk by a margin),
//   2. limited in translation and rotation per control tick (from the last command),
//   3. split into rotation sub-steps of at most max_rot_step (π/16 by default), sent in order.
// No allocation per call.
#pragma once
#include <array>

#include <Eigen/Core>

#include "deploy/tcp_pose.h"

namespace dq::deploy {

struct SafetyConfig {
  Eigen::Vector3d box_min{0.2, -0.4, 0.0}, box_max{0.8, 0.4, 0.4};  // metres, base frame
  double margin = 0.002;
  double max_translation_per_tick = 0.05;  // metres
  double max_rotation_per_tick = 0.5;      // radians
  double max_rot_step = M_PI / 16;         // radians per sub-step sent to the arm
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
  explicit SafetyFilter(const SafetyConfig& cfg = {});
  // The pose the arm is at / was last commanded to; must be set before the first filter().
  void reset(const TcpPose& current);
  const TcpPose& last() const { return last_; }
  // Filters a target and advances the last command to the final sub-step.
  void filter(const TcpPose& target, SafetyResult* out);
  const SafetyConfig& config() const { return cfg_; }

 private:
  SafetyConfig cfg_;
  TcpPose last_;
  bool has_last_ = false;
};

}  // namespace dq::deploy
