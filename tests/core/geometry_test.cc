#include "core/geometry.h"

#include <gtest/gtest.h>

#include <cmath>

namespace dq::geom {
namespace {

TEST(Geometry, QuaternionMatrixKnownValues) {
  // 90 degrees about z: (w, x, y, z) = (cos 45, 0, 0, sin 45) maps x to y.
  double h = std::sqrt(0.5);
  Eigen::Matrix3d R = quat_to_matrix({h, 0, 0, h});
  Eigen::Matrix3d want;
  want << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_TRUE(R.isApprox(want, 1e-12));
  auto q = matrix_to_quat(R);
  EXPECT_NEAR(q[0], h, 1e-12);
  EXPECT_NEAR(q[3], h, 1e-12);
  auto q2 = matrix_to_quat(quat_to_matrix({-h, 0, 0, -h}));  // same rotation, w made positive
  EXPECT_NEAR(q2[0], h, 1e-12);
}

TEST(Geometry, SixDIsTheFirstTwoColumnsAndGramSchmidtRecovers) {
  Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  auto r6 = matrix_to_6d(R);
  EXPECT_DOUBLE_EQ(r6[0], R(0, 0));
  EXPECT_DOUBLE_EQ(r6[1], R(1, 0));
  EXPECT_DOUBLE_EQ(r6[5], R(2, 1));
  EXPECT_TRUE(sixd_to_matrix(r6).isApprox(R, 1e-12));
  // Non-orthonormal input still gives a rotation.
  std::array<double, 6> noisy = {2, 0.1, 0, 0.3, 1.5, 0.2};
  Eigen::Matrix3d M = sixd_to_matrix(noisy);
  EXPECT_TRUE((M * M.transpose()).isApprox(Eigen::Matrix3d::Identity(), 1e-12));
  EXPECT_NEAR(M.determinant(), 1.0, 1e-12);
  EXPECT_TRUE(M.col(0).isApprox(Eigen::Vector3d(2, 0.1, 0).normalized(), 1e-12));
}

TEST(Geometry, RotationStepsAreBoundedAndEndAtTheTarget) {
  Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d B = Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  EXPECT_NEAR(rotation_angle(A, B), 1.0, 1e-12);
  auto steps = rotation_steps(A, B, M_PI / 16);
  ASSERT_EQ(steps.size(), 6u);  // ceil(1.0 / 0.19635) = 6
  Eigen::Matrix3d prev = A;
  for (const auto& S : steps) {
    EXPECT_LE(rotation_angle(prev, S), M_PI / 16 + 1e-12);
    prev = S;
  }
  EXPECT_TRUE(steps.back().isApprox(B, 1e-12));
  EXPECT_EQ(rotation_steps(A, A, M_PI / 16).size(), 1u);
  Eigen::Matrix3d T = rotate_towards(A, B, 0.25);
  EXPECT_NEAR(rotation_angle(A, T), 0.25, 1e-12);
  EXPECT_NEAR(rotation_angle(T, B), 0.75, 1e-12);
}

}  // namespace
}  // namespace dq::geom
