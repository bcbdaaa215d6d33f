#include "sim/ik.h"

#include <Eigen/Dense>
#include <algorithm>
#include <string>

#include "core/error.h"

namespace dq::sim {

Ik::Ik(const mjModel* m, IkOptions opt) : m_(m), d_(mj_makeData(m)), opt_(opt) {
  site_ = mj_name2id(m, mjOBJ_SITE, kTcpSite);
  if (site_ < 0) throw dq::Error("model has no TCP site '" + std::string(kTcpSite) + "'");
  for (int i = 0; i < kArmDof; ++i) {
    int j = mj_name2id(m, mjOBJ_JOINT, kArmJointNames[i]);
    if (j < 0) throw dq::Error(std::string("model has no arm joint ") + kArmJointNames[i]);
    qadr_[i] = m->jnt_qposadr[j];
    dadr_[i] = m->jnt_dofadr[j];
  }
}

Ik::~Ik() { mj_deleteData(d_); }

void Ik::set_q(const std::array<double, kArmDof>& q) const {
  for (int i = 0; i < kArmDof; ++i) d_->qpos[qadr_[i]] = q[i];
  mj_kinematics(m_, d_);
  mj_comPos(m_, d_);
}

Pose Ik::fk(const std::array<double, kArmDof>& q) const {
  set_q(q);
  Pose p;
  p.p = Eigen::Map<const Eigen::Vector3d>(d_->site_xpos + 3 * site_);
  Eigen::Matrix3d R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(d_->site_xmat + 9 * site_);
  p.q = Eigen::Quaterniond(R).normalized();
  return p;
}

IkResult Ik::solve(const Pose& target, const std::array<double, kArmDof>& q_start,
                   const std::array<double, kArmDof>& q_rest) const {
  const auto& lim = arm_joint_limits();
  IkResult r;
  r.q = q_start;
  for (int i = 0; i < kArmDof; ++i)
    r.q[i] = std::clamp(r.q[i], lim[i].lo + opt_.limit_margin, lim[i].hi - opt_.limit_margin);
  if (jp_.cols() != m_->nv) {
    jp_.resize(3, m_->nv);
    jr_.resize(3, m_->nv);
  }
  auto& jp = jp_;
  auto& jr = jr_;
  Eigen::Matrix<double, 6, kArmDof> J;
  Eigen::Matrix<double, 6, 1> e;
  const Eigen::Quaterniond qt = target.q.normalized();
  for (int it = 0;; ++it) {
    Pose cur = fk(r.q);
    Eigen::Vector3d ep = target.p - cur.p;
    Eigen::Vector3d er = rotation_error(cur.q, qt);
    r.pos_error = ep.norm();
    r.rot_error = er.norm();
    r.iterations = it;
    if (r.pos_error < opt_.tol_pos && r.rot_error < opt_.tol_rot) {
      r.converged = true;
      break;
    }
    if (it >= opt_.max_iterations) break;
    mj_jacSite(m_, d_, jp.data(), jr.data(), site_);
    for (int i = 0; i < kArmDof; ++i) {
      J.block<3, 1>(0, i) = jp.col(dadr_[i]);
      J.block<3, 1>(3, i) = opt_.rot_weight * jr.col(dadr_[i]);
    }
    e.head<3>() = ep;
    e.tail<3>() = opt_.rot_weight * er;
    // Joints pinned at a limit and pushed outward would only absorb the step: drop them.
    Eigen::Matrix<double, kArmDof, 1> active = Eigen::Matrix<double, kArmDof, 1>::Ones();
    Eigen::Matrix<double, 6, 6> A = J * J.transpose();
    A.diagonal().array() += opt_.damping * opt_.damping;
    Eigen::Matrix<double, kArmDof, 1> dq = J.transpose() * A.ldlt().solve(e);
    for (int i = 0; i < kArmDof; ++i) {
      bool at_lo = r.q[i] <= lim[i].lo + opt_.limit_margin + 1e-9 && dq[i] < 0;
      bool at_hi = r.q[i] >= lim[i].hi - opt_.limit_margin - 1e-9 && dq[i] > 0;
      if (at_lo || at_hi) active[i] = 0;
    }
    if (active.sum() < kArmDof) {
      Eigen::Matrix<double, 6, kArmDof> Ja = J * active.asDiagonal();
      Eigen::Matrix<double, 6, 6> Aa = Ja * Ja.transpose();
      Aa.diagonal().array() += opt_.damping * opt_.damping;
      dq = Ja.transpose() * Aa.ldlt().solve(e);
    }
    // Null-space pull toward the rest posture (does not disturb the TCP to first order).
    Eigen::Matrix<double, kArmDof, 1> z;
    for (int i = 0; i < kArmDof; ++i) z[i] = opt_.null_gain * (q_rest[i] - r.q[i]) * active[i];
    Eigen::Matrix<double, kArmDof, kArmDof> Jpinv_J = J.transpose() * A.ldlt().solve(J);
    dq += (Eigen::Matrix<double, kArmDof, kArmDof>::Identity() - Jpinv_J) * z;
    double mx = dq.cwiseAbs().maxCoeff();
    if (mx > opt_.max_step) dq *= opt_.max_step / mx;
    for (int i = 0; i < kArmDof; ++i)
      r.q[i] = std::clamp(r.q[i] + dq[i], lim[i].lo + opt_.limit_margin, lim[i].hi - opt_.limit_margin);
  }
  return r;
}

}  // namespace dq::sim
