// dq/quant: principal component analysis of raw hand states (Eigen's symmetric
// eigensolver on the covariance matrix).
#pragma once
#include <Eigen/Core>

namespace dq::quant {

struct Pca {
  Eigen::VectorXd mean;        // D
  Eigen::MatrixXd components;  // D x D, column i = i-th principal axis (unit length)
  Eigen::VectorXd variance;    // D, descending (covariance with the 1/(N-1) normalisation)
  Eigen::VectorXd explained;   // variance / total variance
  // Projection of x (rows) on component i: (x - mean) . components.col(i)
  Eigen::VectorXd project(const Eigen::MatrixXd& x, int i = 0) const;
};

// Sign convention: each axis is oriented so that its largest-magnitude entry is positive
// (for the ROHand, PC1 then points from open towards closed). Throws dq::Error for fewer
// than 2 rows.
Pca fit_pca(const Eigen::MatrixXd& x);

}  // namespace dq::quant
