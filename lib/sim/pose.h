// dq/sim: rigid poses (position + unit quaternion) in the robot base frame.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>

namespace dq::sim {

struct Pose {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();

  Eigen::Matrix3d R() const { return q.toRotationMatrix(); }
  // x y z qw qx qy qz (the episode format's TCP layout).
  std::array<double, 7> to_array() const {
    Eigen::Quaterniond u = q.normalized();
    if (u.w() < 0) u.coeffs() *= -1;  // canonical hemisphere
    return {p.x(), p.y(), p.z(), u.w(), u.x(), u.y(), u.z()};
  }
  static Pose from_array(const std::array<double, 7>& a) {
    Pose r;
    r.p = {a[0], a[1], a[2]};
    r.q = Eigen::Quaterniond(a[3], a[4], a[5], a[6]).normalized();
    return r;
  }
};

// Rotation vector (axis * angle) of the rotation taking a to b, in the base frame:
// b = exp(w) * a.
inline Eigen::Vector3d rotation_error(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  Eigen::Quaterniond d = b * a.conjugate();
  if (d.w() < 0) d.coeffs() *= -1;
  Eigen::AngleAxisd aa(d.normalized());
  return aa.axis() * aa.angle();
}

inline Eigen::Quaterniond exp_rotation(const Eigen::Vector3d& w) {
  double a = w.norm();
  if (a < 1e-12) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a));
}

}  // namespace dq::sim
