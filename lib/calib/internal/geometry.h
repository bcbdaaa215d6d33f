// dq/calib internal: rigid transforms as Eigen::Isometry3d and conversions.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace dq::calib::internal {

using Iso = Eigen::Isometry3d;

inline Iso to_iso(const std::array<double, 16>& T) {
  Iso r = Iso::Identity();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 4; ++j) r.matrix()(i, j) = T[4 * i + j];
  return r;
}
inline std::array<double, 16> to_array(const Iso& T) {
  std::array<double, 16> a{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) a[4 * i + j] = T.matrix()(i, j);
  return a;
}
inline Iso pose_iso(const std::array<double, 7>& p) {
  Iso r = Iso::Identity();
  r.linear() = Eigen::Quaterniond(p[3], p[4], p[5], p[6]).normalized().toRotationMatrix();
  r.translation() = Eigen::Vector3d(p[0], p[1], p[2]);
  return r;
}
// Rotation angle (deg), precise near zero (atan2 of the quaternion, not acos of the trace).
inline double angle_deg(const Eigen::Matrix3d& R) {
  Eigen::Quaterniond q(R);
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())) * 180.0 / M_PI;
}
// Chordal L2 mean of rotations (projected back onto SO(3)) and mean of translations.
Iso mean_pose(const std::vector<Iso>& poses);

}  // namespace dq::calib::internal
