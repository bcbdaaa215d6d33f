#include "core/geometry.h"

#include <algorithm>
#include <cmath>

namespace dq::geom {

Eigen::Matrix3d quat_to_matrix(const std::array<double, 4>& q) {
  return Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
}

std::array<double, 4> matrix_to_quat(const Eigen::Matrix3d& R) {
  Eigen::Quaterniond q(R);
  q.normalize();
  if (q.w() < 0) q.coeffs() *= -1;
  return {q.w(), q.x(), q.y(), q.z()};
}

std::array<double, 6> matrix_to_6d(const Eigen::Matrix3d& R) {
  return {R(0, 0), R(1, 0), R(2, 0), R(0, 1), R(1, 1), R(2, 1)};
}

Eigen::Matrix3d sixd_to_matrix(const double* r) {
  Eigen::Vector3d a(r[0], r[1], r[2]), b(r[3], r[4], r[5]);
  Eigen::Vector3d c0 = a.normalized();
  Eigen::Vector3d c1 = (b - c0.dot(b) * c0).normalized();
  Eigen::Matrix3d R;
  R.col(0) = c0;
  R.col(1) = c1;
  R.col(2) = c0.cross(c1);
  return R;
}

double rotation_angle(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  double c = ((A * B.transpose()).trace() - 1.0) / 2.0;
  return std::acos(std::clamp(c, -1.0, 1.0));
}

std::vector<Eigen::Matrix3d> rotation_steps(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B, double max_step) {
  double angle = rotation_angle(A, B);
  int n = std::max(1, static_cast<int>(std::ceil(angle / max_step - 1e-12)));
  Eigen::Quaterniond qa(A), qb(B);
  std::vector<Eigen::Matrix3d> out;
  out.reserve(n);
  for (int i = 1; i <= n; ++i) out.push_back(qa.slerp(static_cast<double>(i) / n, qb).toRotationMatrix());
  return out;
}

Eigen::Matrix3d rotate_towards(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B, double max_angle) {
  double angle = rotation_angle(A, B);
  if (angle <= max_angle) return B;
  Eigen::Quaterniond qa(A), qb(B);
  return qa.slerp(max_angle / angle, qb).toRotationMatrix();
}

}  // namespace dq::geom
