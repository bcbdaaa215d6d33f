// dq/sim: inverse kinematics for the arm's TCP — damped least squares on MuJoCo's site
// Jacobian, joint limits enforced by clamping each step with a margin, redundancy resolved
// by a null-space pull toward a rest posture.
#pragma once
#include <mujoco/mujoco.h>

#include <array>

#include "sim/pose.h"
#include "sim/robot.h"

namespace dq::sim {

struct IkOptions {
  int max_iterations = 60;
  double damping = 0.03;          // lambda of the damped pseudo-inverse
  double tol_pos = 4e-4;          // m
  double tol_rot = 4e-3;          // rad
  double max_step = 0.15;         // rad, per iteration and joint
  double limit_margin = 0.02;     // rad kept away from every joint limit
  double null_gain = 0.08;        // pull toward the rest posture in the null space
  double rot_weight = 0.5;        // metres per radian in the error norm
};

struct IkResult {
  std::array<double, kArmDof> q{};
  double pos_error = 0, rot_error = 0;  // residuals at q (m, rad)
  int iterations = 0;
  bool converged = false;
};

// Owns a private mjData so it never disturbs the simulation state.
class Ik {
 public:
  explicit Ik(const mjModel* m, IkOptions opt = {});
  ~Ik();
  Ik(const Ik&) = delete;
  Ik& operator=(const Ik&) = delete;

  IkResult solve(const Pose& target, const std::array<double, kArmDof>& q_start,
                 const std::array<double, kArmDof>& q_rest) const;
  // Forward kinematics of the TCP site at joint positions q.
  Pose fk(const std::array<double, kArmDof>& q) const;
  const IkOptions& options() const { return opt_; }

 private:
  void set_q(const std::array<double, kArmDof>& q) const;
  const mjModel* m_;
  mjData* d_;
  IkOptions opt_;
  int site_;
  std::array<int, kArmDof> qadr_{}, dadr_{};
  // Jacobian scratch (3 x nv each), allocated once: solve() runs every control tick and must
  // not allocate. solve() is therefore not safe to call concurrently on one Ik (it never was:
  // it writes the scratch mjData too).
  mutable Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor> jp_, jr_;
};

}  // namespace dq::sim
