#include "deploy/safety.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "core/error.h"
#include "core/geometry.h"

namespace dq::deploy {

SafetyFilter::SafetyFilter(const SafetyConfig& cfg, double control_hz) : cfg_(cfg) {
  if (!((cfg.box_max - cfg.box_min).array() > 2 * cfg.margin).all()) throw UsageError("safety box is empty after the margin");
  if (!(cfg.max_rot_step > 0) || !(cfg.max_speed > 0) || !(cfg.max_angular_speed > 0) || !std::isfinite(cfg.max_speed) ||
      !std::isfinite(cfg.max_angular_speed))
    throw UsageError(fmt::format("safety limits must be positive and finite (max_speed {} m/s, max_angular_speed {} rad/s, "
                                 "max_rot_step {} rad)",
                                 cfg.max_speed, cfg.max_angular_speed, cfg.max_rot_step));
  if (!(control_hz > 0 && control_hz <= 1000)) throw UsageError(fmt::format("control rate {} Hz: must be in (0, 1000]", control_hz));
  max_step_ = cfg.max_speed / control_hz;
  max_rot_ = std::min(cfg.max_angular_speed / control_hz, M_PI);  // a rotation is at most pi anyway
  if (max_rot_ / cfg.max_rot_step > SafetyResult::kMaxSteps)
    throw UsageError(fmt::format("max_angular_speed / control rate / max_rot_step = {:.1f} exceeds the {} sub-steps of a tick",
                                 max_rot_ / cfg.max_rot_step, SafetyResult::kMaxSteps));
}

void SafetyFilter::reset(const TcpPose& current) {
  last_ = current;
  has_last_ = true;
}

void SafetyFilter::filter(const TcpPose& target, SafetyResult* out) {
  DQ_CHECK(has_last_);
  out->n = 0;
  out->clipped = false;
  out->rate_limited = false;
  if (!target.p.allFinite() || !target.R.allFinite())
    throw Error("safety filter", fmt::format("a non-finite TCP target was refused (position {:.4g} {:.4g} {:.4g})", target.p.x(),
                                             target.p.y(), target.p.z()));
  Eigen::Vector3d lo = cfg_.box_min.array() + cfg_.margin, hi = cfg_.box_max.array() - cfg_.margin;
  Eigen::Vector3d p = target.p.cwiseMax(lo).cwiseMin(hi);
  out->clipped = p != target.p;
  Eigen::Vector3d d = p - last_.p;
  double dn = d.norm();
  if (!(dn <= max_step_)) {
    p = last_.p + d * (max_step_ / dn);
    out->rate_limited = true;
  }
  Eigen::Matrix3d R = target.R;
  if (!(geom::rotation_angle(last_.R, R) <= max_rot_)) {
    R = geom::rotate_towards(last_.R, R, max_rot_);
    out->rate_limited = true;
  }
  // Sub-steps: rotation split into pieces <= max_rot_step, translation interpolated alongside.
  double angle = geom::rotation_angle(last_.R, R);
  int n = std::clamp(static_cast<int>(std::ceil(angle / cfg_.max_rot_step - 1e-12)), 1, SafetyResult::kMaxSteps);
  Eigen::Quaterniond qa(last_.R), qb(R);
  for (int i = 1; i <= n; ++i) {
    double f = static_cast<double>(i) / n;
    out->steps[i - 1].p = last_.p + (p - last_.p) * f;
    out->steps[i - 1].R = i == n ? R : qa.slerp(f, qb).toRotationMatrix();
  }
  out->n = n;
  last_.p = p;
  last_.R = R;
}

}  // namespace dq::deploy
