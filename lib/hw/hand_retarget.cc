#include "hw/hand_retarget.h"

#include <fmt/format.h>
#include <nlopt.h>

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "core/error.h"
#include "sim/robot.h"

namespace dq::hw {
namespace {

using Vec = Eigen::Vector3d;
constexpr int kDof = episode::kHandDof;

// XRHand indices of each digit's root and its chain to the tip (thumb, index, middle, ring, little).
constexpr int kRoot[5] = {1, 6, 11, 16, 21};
constexpr int kTip[5] = {4, 9, 14, 19, 24};
constexpr int kWrist = 0, kIndexKnuckle = 6, kMiddleKnuckle = 11, kLittleKnuckle = 21;

[[noreturn]] void bad(const std::string& why) { throw Error("hand tracking", why); }

// The human targets of one frame, in the robot hand frame's conventions, already scaled.
struct Targets {
  std::array<Vec, 5> digit;  // s_d * root->tip
  std::array<Vec, 2> pinch;  // s * (finger tip - thumb tip), index and middle
};

Targets targets_of(const XrHand& h) {
  for (const auto& p : h.joints) {
    if (!p.allFinite()) bad("a joint position is not finite");
    if (!(p.cwiseAbs().maxCoeff() <= kXrMaxPosition))
      bad(fmt::format("a joint at ({:.4g}, {:.4g}, {:.4g}) m is beyond {:g} m of the origin", p.x(), p.y(), p.z(), kXrMaxPosition));
  }
  const auto& J = h.joints;
  Vec y = J[kIndexKnuckle] - J[kLittleKnuckle];
  if (!(y.norm() >= 0.01)) bad(fmt::format("the index and little knuckles are {:.1f} mm apart: not a hand", 1000 * y.norm()));
  y.normalize();
  Vec z = J[kMiddleKnuckle] - J[kWrist];
  z -= z.dot(y) * y;
  if (!(z.norm() >= 0.01)) bad("the wrist lies on the knuckles' line: not a hand");
  z.normalize();
  const Vec x = h.right ? Vec(y.cross(z)) : Vec(-y.cross(z));
  Eigen::Matrix3d R;  // rows: the hand axes in the input frame
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  const auto robot_len = sim::hand_digit_lengths();
  Targets t;
  double mean_s = 0;
  std::array<Vec, 5> tip;
  for (int d = 0; d < 5; ++d) {
    double len = 0;
    for (int j = kRoot[d]; j < kTip[d]; ++j) len += (J[j + 1] - J[j]).norm();
    if (!(len >= 0.005 && len <= 0.5)) bad(fmt::format("digit {} is {:.1f} mm long: not a hand", d, 1000 * len));
    const double s = robot_len[d] / len;
    mean_s += s / 5;
    t.digit[d] = s * (R * (J[kTip[d]] - J[kRoot[d]]));
    tip[d] = R * J[kTip[d]];
  }
  for (int f = 0; f < 2; ++f) t.pinch[f] = mean_s * (tip[1 + f] - tip[0]);
  return t;
}

struct Problem {
  const Targets* t;
  const RetargetConfig* cfg;
  const double* prev;
  bool smooth;
  int evaluations = 0;
};

double cost(const Problem& p, const double* qv) {
  std::array<double, kDof> q;
  std::copy(qv, qv + kDof, q.begin());
  const sim::HandKeypoints k = sim::hand_keypoints(q);
  double c = 0;
  for (int d = 0; d < 5; ++d) c += (p.t->digit[d] - (k.tip[d] - k.root[d])).squaredNorm();
  for (int f = 0; f < 2; ++f) c += p.cfg->pinch_weight * (p.t->pinch[f] - (k.tip[1 + f] - k.tip[0])).squaredNorm();
  if (p.smooth)
    for (int i = 0; i < kDof; ++i) c += p.cfg->smooth_weight * (q[i] - p.prev[i]) * (q[i] - p.prev[i]);
  return c;
}

double objective(unsigned n, const double* x, double* grad, void* data) {
  auto& p = *static_cast<Problem*>(data);
  ++p.evaluations;
  if (grad) {
    double xx[kDof];
    std::copy(x, x + n, xx);
    constexpr double h = 1e-6;
    for (unsigned i = 0; i < n; ++i) {
      xx[i] = x[i] + h;
      const double a = cost(p, xx);
      xx[i] = x[i] - h;
      const double b = cost(p, xx);
      xx[i] = x[i];
      grad[i] = (a - b) / (2 * h);
    }
  }
  return cost(p, x);
}

}  // namespace

HandRetargeter::HandRetargeter(const RetargetConfig& cfg) : cfg_(cfg) {
  if (!(cfg.pinch_weight >= 0) || !(cfg.smooth_weight >= 0) || cfg.max_evaluations < 10)
    throw UsageError("hand retargeting: weights must be >= 0 and max_evaluations >= 10");
}

RetargetResult HandRetargeter::retarget(const XrHand& hand) {
  const Targets t = targets_of(hand);
  const auto& ranges = sim::hand_joint_ranges();
  double lo[kDof], hi[kDof], x[kDof];
  for (int i = 0; i < kDof; ++i) {
    lo[i] = std::min(ranges[i].lo, ranges[i].hi);
    hi[i] = std::max(ranges[i].lo, ranges[i].hi);
    x[i] = have_prev_ ? prev_[i] : 0.5 * (lo[i] + hi[i]);
  }
  Problem p{&t, &cfg_, prev_.data(), have_prev_};
  nlopt_opt opt = nlopt_create(NLOPT_LD_SLSQP, kDof);
  nlopt_set_lower_bounds(opt, lo);
  nlopt_set_upper_bounds(opt, hi);
  nlopt_set_min_objective(opt, objective, &p);
  nlopt_set_xtol_abs1(opt, 1e-5);
  nlopt_set_ftol_abs(opt, 1e-12);
  nlopt_set_maxeval(opt, cfg_.max_evaluations);
  double f = 0;
  const nlopt_result r = nlopt_optimize(opt, x, &f);
  nlopt_destroy(opt);
  if (r < 0 && r != NLOPT_ROUNDOFF_LIMITED) bad(fmt::format("the optimiser failed (NLopt code {})", static_cast<int>(r)));
  RetargetResult out;
  for (int i = 0; i < kDof; ++i) {
    if (!std::isfinite(x[i])) bad(fmt::format("the optimiser's joint {} is not finite", i));  // prev_ kept
    out.q[i] = std::clamp(x[i], lo[i], hi[i]);
  }
  out.cost = f;
  out.evaluations = p.evaluations;
  prev_ = out.q;
  have_prev_ = true;
  return out;
}

}  // namespace dq::hw
