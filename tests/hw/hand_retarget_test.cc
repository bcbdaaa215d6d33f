// Hand-tracking retargeting on synthetic keypoints of known poses: the robot hand's own poses (as a
// larger hand, seen from anywhere, with noise) come back; a human hand's open palm and fist map to
// the ROHand's open and closed ends, monotonically; a left hand maps as the mirrored right one; the
// smoothness term damps jitter; frames that cannot be a hand are refused.
#include "hw/hand_retarget.h"

#include <gtest/gtest.h>

#include <cmath>

#include <Eigen/Geometry>

#include "core/error.h"
#include "core/rng.h"
#include "sim/robot.h"

namespace dq::hw {
namespace {

using Vec = Eigen::Vector3d;
using Q = std::array<double, episode::kHandDof>;

// A frame placing the hand somewhere in the XR space, at scale `s`.
struct Placement {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Vec t = Vec::Zero();
  double s = 1.0;
  Vec operator()(const Vec& p) const { return R * (s * p) + t; }
};

Placement random_placement(Rng& rng, double scale) {
  Placement P;
  P.R = Eigen::AngleAxisd(rng.uniform(-3, 3), Vec(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)).normalized())
            .toRotationMatrix();
  P.t = Vec(rng.uniform(-0.5, 0.5), rng.uniform(0.8, 1.6), rng.uniform(-0.6, 0.0));
  P.s = scale;
  return P;
}

// XR joints from the robot hand's own kinematics: knuckles at the finger roots, the wrist at the
// mount, the joints where the robot's are (its two-link fingers: the last XR joint halfway along the
// distal link).
XrHand robot_as_xr(const Q& q, const Placement& P, Rng* noise = nullptr, double sigma = 0) {
  const sim::HandKeypoints k = sim::hand_keypoints(q);
  const sim::HandKeypoints k0 = sim::hand_keypoints(Q{});
  XrHand h;
  auto put = [&](int i, const Vec& p) {
    Vec n = Vec::Zero();
    if (noise) n = Vec(noise->normal(0, sigma), noise->normal(0, sigma), noise->normal(0, sigma));
    h.joints[i] = P(p) + n;
  };
  put(0, Vec::Zero());
  // Thumb: its rotation joint as the metacarpal joint, then the flexion and distal joints, the tip.
  put(1, k.root[0]);
  put(2, k.thumb_flex);
  put(3, k.distal[0]);
  put(4, k.tip[0]);
  for (int f = 1; f < 5; ++f) {
    const int b = 5 * f;
    put(b, 0.4 * k0.root[f]);  // metacarpal base, in the palm
    put(b + 1, k.root[f]);
    put(b + 2, k.distal[f]);
    put(b + 3, 0.5 * (k.distal[f] + k.tip[f]));  // the robot's distal link stands for two phalanges
    put(b + 4, k.tip[f]);
  }
  return h;
}

// A human right hand (different proportions: three phalanges, longer fingers, a lower thumb) curled
// by c in [0, 1]: knuckle, middle and end joints bend by 1.4c, 1.6c, 1.0c rad towards the palm; the
// thumb opposes and flexes with c.
XrHand human_hand(double c, const Placement& P) {
  XrHand h;
  h.joints[0] = P(Vec::Zero());
  const double knuckle_y[4] = {0.034, 0.012, -0.010, -0.030};
  const double knuckle_z[4] = {0.094, 0.097, 0.092, 0.085};
  const double bones[4][3] = {{0.047, 0.027, 0.022}, {0.052, 0.031, 0.024}, {0.048, 0.029, 0.023}, {0.038, 0.021, 0.020}};
  const double bend[3] = {1.4 * c, 1.6 * c, 1.0 * c};
  for (int f = 0; f < 4; ++f) {
    const int b = 5 * (f + 1);
    Vec p(0, knuckle_y[f], knuckle_z[f]);
    h.joints[b] = P(Vec(0, 0.6 * knuckle_y[f], 0.03));
    h.joints[b + 1] = P(p);
    double a = 0;
    for (int k = 0; k < 3; ++k) {
      a += bend[k];
      p += bones[f][k] * Vec(std::sin(a), 0, std::cos(a));
      h.joints[b + 2 + k] = P(p);
    }
  }
  // Thumb from its metacarpal joint: rotates across the palm (about the fingers' axis) and curls.
  Vec p(0.015, 0.020, 0.030);
  h.joints[1] = P(p);
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(-1.2 * c, Vec::UnitZ()).toRotationMatrix();
  const double tb[3] = {0.040, 0.032, 0.028};
  double a = 0.7;
  for (int k = 0; k < 3; ++k) {
    a += 0.35 * c;
    p += Rz * (tb[k] * Vec(0.25, std::cos(a), std::sin(a)).normalized());
    h.joints[2 + k] = P(p);
  }
  return h;
}

TEST(HandRetarget, RecoversTheRobotHandsOwnPosesFromAnywhereAtAnyScale) {
  const auto& r = sim::hand_joint_ranges();
  Rng rng(11), noise(12);
  double worst = 0, sum = 0;
  int n = 0, evals = 0;
  for (int trial = 0; trial < 40; ++trial) {
    Q q{};
    for (int i = 0; i < episode::kHandDof; ++i) q[i] = rng.uniform(std::min(r[i].lo, r[i].hi), std::max(r[i].lo, r[i].hi));
    const Placement P = random_placement(rng, rng.uniform(0.9, 1.3));  // the operator's hand size
    HandRetargeter rt;  // no previous solution: no smoothing pull
    const RetargetResult out = rt.retarget(robot_as_xr(q, P, &noise, 0.0003));
    evals += out.evaluations;
    for (int i = 0; i < episode::kHandDof; ++i) {
      const double e = std::abs(out.q[i] - q[i]);
      worst = std::max(worst, e);
      sum += e;
      ++n;
    }
  }
  std::printf("robot poses: mean |dq| %.4f rad, worst %.4f rad, %.0f evaluations per frame\n", sum / n, worst, evals / 40.0);
  EXPECT_LT(sum / n, 0.02);
  EXPECT_LT(worst, 0.08);
}

TEST(HandRetarget, AHumanHandsOpenPalmAndFistMapToTheOpenAndClosedEnds) {
  const auto& r = sim::hand_joint_ranges();
  Rng rng(5);
  const Placement P = random_placement(rng, 1.0);
  HandRetargeter rt;
  Q prev{};
  for (int step = 0; step <= 10; ++step) {
    const double c = step / 10.0;
    const RetargetResult out = rt.retarget(human_hand(c, P));
    std::printf("curl %.1f -> q %.3f %.3f %.3f %.3f %.3f %.3f\n", c, out.q[0], out.q[1], out.q[2], out.q[3], out.q[4],
                out.q[5]);
    for (int f = 1; f < 5; ++f) {
      const double lo = std::min(r[f].lo, r[f].hi), hi = std::max(r[f].lo, r[f].hi);
      if (step == 0) EXPECT_LT(out.q[f] - lo, 0.15 * (hi - lo)) << "finger " << f << " open";
      if (step == 10) EXPECT_GT(out.q[f] - lo, 0.75 * (hi - lo)) << "finger " << f << " fist";
      if (step > 0) EXPECT_GE(out.q[f], prev[f] - 0.02) << "finger " << f << " at curl " << c;
    }
    if (step == 10) EXPECT_GT(out.q[5], prev[5] - 0.02);  // the thumb has rotated across the palm
    prev = out.q;
  }
}

TEST(HandRetarget, ALeftHandMapsAsTheMirroredRightHand) {
  Rng rng(8);
  const Placement P = random_placement(rng, 1.1);
  const XrHand right = human_hand(0.6, P);
  XrHand left = right;
  left.right = false;
  for (auto& p : left.joints) p.x() = -p.x();  // a mirror of the whole scene
  HandRetargeter a, b;
  const auto qa = a.retarget(right).q, qb = b.retarget(left).q;
  for (int i = 0; i < episode::kHandDof; ++i) EXPECT_NEAR(qa[i], qb[i], 1e-6) << i;
}

TEST(HandRetarget, TheSmoothnessTermDampsJitter) {
  Rng rng(21), noise(22);
  const Placement P = random_placement(rng, 1.0);
  Q q{};
  q[1] = q[2] = q[3] = q[4] = 0.7;
  q[0] = 0.3;
  q[5] = 0.8;
  auto jitter = [&](double smooth) {
    RetargetConfig cfg;
    cfg.smooth_weight = smooth;
    HandRetargeter rt(cfg);
    double ss = 0;
    int n = 0;
    Q last{};
    for (int t = 0; t < 60; ++t) {
      const auto out = rt.retarget(robot_as_xr(q, P, &noise, 0.002));
      if (t > 0)
        for (int i = 0; i < episode::kHandDof; ++i) ss += (out.q[i] - last[i]) * (out.q[i] - last[i]), ++n;
      last = out.q;
    }
    return std::sqrt(ss / n);
  };
  const double raw = jitter(0), smooth = jitter(RetargetConfig{}.smooth_weight);
  std::printf("frame-to-frame change with 2 mm keypoint noise: %.4f rad without smoothing, %.4f with\n", raw, smooth);
  EXPECT_LT(smooth, 0.7 * raw);
  // The price: lag. A hand that closes at once (open -> q) is followed within 10 frames.
  HandRetargeter rt;
  rt.retarget(robot_as_xr(Q{}, P));
  int frames = 0;
  for (; frames < 30; ++frames) {
    const auto out = rt.retarget(robot_as_xr(q, P));
    double e = 0;
    for (int i = 0; i < episode::kHandDof; ++i) e = std::max(e, std::abs(out.q[i] - q[i]));
    if (e < 0.05) break;
  }
  std::printf("a step from open to the pose is followed within 0.05 rad after %d frames\n", frames + 1);
  EXPECT_LE(frames + 1, 10);
}

TEST(HandRetarget, FramesThatCannotBeAHandAreRefused) {
  HandRetargeter rt;
  Rng rng(1);
  XrHand h = robot_as_xr(Q{}, random_placement(rng, 1.0));
  h.joints[7].y() = std::nan("");
  EXPECT_THROW(rt.retarget(h), Error);
  // Finite but huge joints (squared, they overflow: the solution would be NaN or nonsense): refused,
  // and a good frame afterwards still retargets.
  for (double k : {1e200, 1.7e308}) {
    XrHand big = robot_as_xr(Q{}, random_placement(rng, 1.0));
    for (auto& j : big.joints) j *= k / (1 + j.norm());
    try {
      const auto r = rt.retarget(big);
      FAIL() << "accepted, q[0] = " << r.q[0];
    } catch (const Error& e) {
      EXPECT_EQ(e.where(), "hand tracking");
    }
  }
  XrHand shifted = robot_as_xr(Q{}, random_placement(rng, 1.0));
  for (auto& j : shifted.joints) j.x() += 1e9;
  EXPECT_THROW(rt.retarget(shifted), Error);
  const auto good = rt.retarget(robot_as_xr(Q{}, random_placement(rng, 1.0)));
  for (double q : good.q) EXPECT_TRUE(std::isfinite(q));
  XrHand flat;  // every joint at the origin
  try {
    rt.retarget(flat);
    FAIL() << "accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not a hand"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace dq::hw
