#include "quant/pca.h"

#include <Eigen/Eigenvalues>
#include <fmt/format.h>

#include "core/error.h"

namespace dq::quant {

Eigen::VectorXd Pca::project(const Eigen::MatrixXd& x, int i) const {
  return (x.rowwise() - mean.transpose()) * components.col(i);
}

Pca fit_pca(const Eigen::MatrixXd& x) {
  if (x.rows() < 2) throw Error(fmt::format("pca: need at least 2 samples, got {}", x.rows()));
  Pca p;
  p.mean = x.colwise().mean().transpose();
  Eigen::MatrixXd c = x.rowwise() - p.mean.transpose();
  Eigen::MatrixXd cov = (c.transpose() * c) / static_cast<double>(x.rows() - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(cov);
  if (es.info() != Eigen::Success) throw Error("pca: eigen decomposition failed");
  const int64_t d = x.cols();
  p.components.resize(d, d);
  p.variance.resize(d);
  for (int64_t i = 0; i < d; ++i) {  // Eigen sorts ascending
    p.variance[i] = std::max(0.0, es.eigenvalues()[d - 1 - i]);
    Eigen::VectorXd v = es.eigenvectors().col(d - 1 - i);
    Eigen::Index arg;
    v.cwiseAbs().maxCoeff(&arg);
    if (v[arg] < 0) v = -v;
    p.components.col(i) = v;
  }
  double total = p.variance.sum();
  p.explained = total > 0 ? Eigen::VectorXd(p.variance / total) : Eigen::VectorXd::Zero(d);
  return p;
}

}  // namespace dq::quant
