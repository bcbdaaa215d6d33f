// IK reaches its targets within tolerance and respects the joint limits.
#include "sim/ik.h"

#include <gtest/gtest.h>

#include "core/rng.h"
#include "sim/cell.h"

namespace dq::sim {
namespace {

CellOptions no_cameras() {
  CellOptions o;
  o.cameras.clear();
  return o;
}

TEST(Ik, ReachesRandomReachableTargetsWithinLimits) {
  Cell cell(SceneSpec{}, no_cameras());
  const Ik& ik = cell.ik();
  const auto& lim = arm_joint_limits();
  Rng rng(7);
  int converged = 0, n = 60;
  for (int t = 0; t < n; ++t) {
    // A target the arm can reach: forward kinematics of a random posture near the workspace.
    std::array<double, kArmDof> q = arm_home();
    for (int i = 0; i < kArmDof; ++i)
      q[i] = std::clamp(q[i] + rng.uniform(-0.6, 0.6), lim[i].lo + 0.05, lim[i].hi - 0.05);
    Pose target = ik.fk(q);
    IkResult r = ik.solve(target, arm_home(), arm_home());
    for (int i = 0; i < kArmDof; ++i) {
      EXPECT_GE(r.q[i], lim[i].lo) << "joint " << i;
      EXPECT_LE(r.q[i], lim[i].hi) << "joint " << i;
    }
    if (r.converged) {
      ++converged;
      Pose got = ik.fk(r.q);
      EXPECT_LT((got.p - target.p).norm(), 1e-3);
      EXPECT_LT(rotation_error(got.q, target.q).norm(), 5e-3);
    }
  }
  EXPECT_GE(converged, n * 9 / 10);
}

TEST(Ik, UnreachableTargetStaysWithinLimits) {
  Cell cell(SceneSpec{}, no_cameras());
  const Ik& ik = cell.ik();
  const auto& lim = arm_joint_limits();
  Pose far;
  far.p = {1.6, 0.0, 0.3};  // beyond the 0.78 m reach
  IkResult r = ik.solve(far, arm_home(), arm_home());
  EXPECT_FALSE(r.converged);
  for (int i = 0; i < kArmDof; ++i) {
    EXPECT_GE(r.q[i], lim[i].lo);
    EXPECT_LE(r.q[i], lim[i].hi);
  }
  // It gets as close as the arm allows: the TCP stretches toward the target.
  Pose got = ik.fk(r.q);
  EXPECT_GT(got.p.x(), 0.7);
}

TEST(Ik, ControllerTracksTcpTargetsInSimulation) {
  Cell cell(SceneSpec{}, no_cameras());
  Pose start = cell.tcp();
  Pose target = start;
  target.p += Eigen::Vector3d(0.05, 0.10, -0.12);
  target.q = exp_rotation(Eigen::Vector3d(0, 0, 0.6)) * start.q;
  for (int k = 0; k < 40; ++k) {
    cell.command_tcp(target);
    cell.step();
  }
  Pose got = cell.tcp();
  EXPECT_LT((got.p - target.p).norm(), 0.01) << got.p.transpose();
  EXPECT_LT(rotation_error(got.q, target.q).norm(), 0.05);
}

TEST(Ik, CommandsAreRateLimited) {
  Cell cell(SceneSpec{}, no_cameras());
  Pose start = cell.tcp_command();
  Pose target = start;
  target.p.x() += 0.3;
  cell.command_tcp(target);
  double moved = (cell.tcp_command().p - start.p).norm();
  EXPECT_LE(moved, cell.options().max_lin_speed / cell.options().control_hz + 1e-9);
  EXPECT_GT(moved, 0.0);
}

}  // namespace
}  // namespace dq::sim
