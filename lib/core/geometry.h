// dq/core: rotation conventions shared by every stage.
//   quaternion: scalar first (w, x, y, z), unit, as in the episode format;
//   6-D rotation: the first two COLUMNS of the rotation matrix, (r00 r10 r20, r01 r11 r21)
//   (Zhou et al. 2019); back to a matrix by Gram-Schmidt, so any 6 numbers with independent
//   halves map to a valid rotation. (pytorch3d's matrix_to_rotation_6d, used by RISE, takes
//   the first two rows instead: the transpose convention. dq uses columns throughout.)
#pragma once
#include <array>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace dq::geom {

Eigen::Matrix3d quat_to_matrix(const std::array<double, 4>& wxyz);
std::array<double, 4> matrix_to_quat(const Eigen::Matrix3d& R);  // w >= 0
std::array<double, 6> matrix_to_6d(const Eigen::Matrix3d& R);
Eigen::Matrix3d sixd_to_matrix(const double* r6);
inline Eigen::Matrix3d sixd_to_matrix(const std::array<double, 6>& r6) { return sixd_to_matrix(r6.data()); }
// Geodesic angle between two rotations, in [0, pi].
double rotation_angle(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B);
// Rotations from A (exclusive) to B (inclusive) along the geodesic, n = ceil(angle / max_step)
// of them (at least 1), each step at most max_step.
std::vector<Eigen::Matrix3d> rotation_steps(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B, double max_step);
// The rotation at most max_angle from A towards B along the geodesic.
Eigen::Matrix3d rotate_towards(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B, double max_angle);

}  // namespace dq::geom
