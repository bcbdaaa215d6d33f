#include "sim/teleop.h"

#include <algorithm>

namespace dq::sim {

Pose TeleopMapper::arm_target(const TeleopInput& in, const Pose& current_command) {
  if (!in.clutch) {
    engaged_ = false;
    return current_command;
  }
  if (!engaged_) {
    engaged_ = true;
    ctrl_ref_ = in.controller;
    tcp_ref_ = current_command;
  }
  Pose t;
  t.p = tcp_ref_.p + (in.controller.p - ctrl_ref_.p);
  t.q = (in.controller.q * ctrl_ref_.q.conjugate() * tcp_ref_.q).normalized();
  return t;
}

double glove_to_rad(int joint, double channel) {
  const auto& r = hand_joint_ranges()[joint];
  return r.lo + std::clamp(channel, 0.0, 1.0) * (r.hi - r.lo);
}

double rad_to_glove(int joint, double rad) {
  const auto& r = hand_joint_ranges()[joint];
  return std::clamp((rad - r.lo) / (r.hi - r.lo), 0.0, 1.0);
}

std::array<double, kHandDof> TeleopMapper::hand_target(const TeleopInput& in) const {
  std::array<double, kHandDof> h;
  for (int i = 0; i < kHandDof; ++i) h[i] = glove_to_rad(i, in.glove[i]);
  return h;
}

}  // namespace dq::sim
