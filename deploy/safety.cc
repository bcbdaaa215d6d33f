#include "deploy/safety.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "core/error.h"
#include "core/geometry.h"

namespace dq::deploy {

SafetyFilter::SafetyFilter(const SafetyConfig& cfg) : cfg_(cfg) {
  if (!((cfg.box_max - cfg.box_min).array() > 2 * cfg.margin).all()) throw UsageError("safety box is empty after the margin");
  if (!(cfg.max_rot_step > 0) || !(cfg.max_translation_per_tick > 0) || !(cfg.max_rotation_per_tick > 0))
    throw UsageError("safety limits must be positive");
  if (cfg.max_rotation_per_tick / cfg.max_rot_step > SafetyResult::kMaxSteps)
    throw UsageError("max_rotation_per_tick / max_rot_step exceeds the sub-step limit");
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
  Eigen::Vector3d lo = cfg_.box_min.array() + cfg_.margin, hi = cfg_.box_max.array() - cfg_.margin;
  Eigen::Vector3d p = target.p.cwiseMax(lo).cwiseMin(hi);
  out->clipped = (p - target.p).norm() > 0;
  Eigen::Vector3d d = p - last_.p;
  double dn = d.norm();
  if (dn > cfg_.max_translation_per_tick) {
    p = last_.p + d * (cfg_.max_translation_per_tick / dn);
    out->rate_limited = true;
  }
  Eigen::Matrix3d R = target.R;
  if (geom::rotation_angle(last_.R, R) > cfg_.max_rotation_per_tick) {
    R = geom::rotate_towards(last_.R, R, cfg_.max_rotation_per_tick);
    out->rate_limited = true;
  }
  // Sub-steps: rotation split into pieces <= max_rot_step, translation interpolated alongside.
  double angle = geom::rotation_angle(last_.R, R);
  int n = std::max(1, static_cast<int>(std::ceil(angle / cfg_.max_rot_step - 1e-12)));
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
