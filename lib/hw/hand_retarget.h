// dq/hw: hand tracking -> the ROHand's six joints, for labs without the glove (Quest 3 hand tracking
// through WebXR: 25 joints per hand).
//
// Vector retargeting, as dex-retargeting's "vector" optimiser does it: each frame the robot joints
// q (kHandJointNames order, within the ROHand's ranges) minimise
//
//   sum_d |s_d h_d - r_d(q)|^2  +  w_pinch sum_{f in index, middle} |s (h_f - h_thumb) - (r_f(q) - r_thumb(q))|_tips^2
//   + w_smooth |q - q_prev|^2
//
// where h_d is digit d's root-to-tip vector of the human hand, in its hand frame, r_d(q) the robot's
// (sim::hand_keypoints), s_d the ratio of the robot digit's straight length to the human digit's
// bone lengths in this frame (so an operator's hand of any size maps onto the robot's), s their mean,
// and the pinch terms compare thumb-tip-to-finger-tip vectors (they make pinches close). NLopt's
// SLSQP (gradient by central differences), started from the previous solution.
//
// The human hand frame matches the robot's (TCP axes): y from the little finger's knuckle to the
// index's, z from the wrist to the middle knuckle made orthogonal to y, x = y x z the palm normal
// (for a left hand the mirror, -y x z, so a left hand maps as a right one would).
//
// Joints (WebXR XRHand order): 0 wrist; 1-4 thumb metacarpal, proximal, distal, tip; 5-9 index
// metacarpal, proximal, intermediate, distal, tip; 10-14 middle; 15-19 ring; 20-24 little. The
// digits' roots: the thumb's metacarpal joint, the fingers' proximal phalanx joints (knuckles).
#pragma once
#include <array>

#include <Eigen/Core>

#include "data_formats/episode.h"

namespace dq::hw {

inline constexpr int kXrHandJoints = 25;
// Metres from the XR reference space's origin: controller positions and hand joints farther away
// are refused (parse_xr_message, HandRetargeter) — room-scale tracking never reports them, and
// larger values overflow once squared, rotated or scaled.
inline constexpr double kXrMaxPosition = 100;

struct XrHand {
  XrHand() { joints.fill(Eigen::Vector3d::Zero()); }
  bool right = true;
  std::array<Eigen::Vector3d, kXrHandJoints> joints;  // any right-handed frame, metres
};

struct RetargetConfig {
  double pinch_weight = 0.5;
  double smooth_weight = 8e-3;  // m^2 per rad^2: 0.1 rad of change costs as much as 9 mm of error
  int max_evaluations = 400;
};

struct RetargetResult {
  std::array<double, episode::kHandDof> q{};
  double cost = 0;       // the objective at q (m^2)
  int evaluations = 0;   // objective evaluations
};

class HandRetargeter {
 public:
  explicit HandRetargeter(const RetargetConfig& cfg = {});
  // Throws dq::Error("hand tracking", reason) for a frame that cannot be a hand: non-finite joints
  // or joints beyond kXrMaxPosition, knuckles on top of each other, a digit of zero length or
  // longer than 0.5 m; and when the solution is not finite (the previous one is then kept).
  RetargetResult retarget(const XrHand& hand);
  void reset() { have_prev_ = false; }  // forget the previous solution (a new operator, a lost hand)

 private:
  RetargetConfig cfg_;
  std::array<double, episode::kHandDof> prev_{};
  bool have_prev_ = false;
};

}  // namespace dq::hw
