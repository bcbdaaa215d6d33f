// dq/quant: k-means (k-means++ seeding + Lloyd iterations), in double precision.
// Used to initialise codebooks from data and as the yardstick for any K-state quantizer:
// the best K-point quantizer k-means finds bounds from below the MSE any K hand states
// can reach (up to k-means' own local optimum).
#pragma once
#include <cstdint>

#include <Eigen/Core>

#include "core/rng.h"

namespace dq::quant {

struct KMeansResult {
  Eigen::MatrixXd centers;     // K x D
  Eigen::VectorXi assignment;  // N
  double mse = 0;              // mean over points and dims of the squared distance to the center
  int iterations = 0;
};

// k-means++ seeding then Lloyd until assignments stop changing or max_iter; the best of
// `restarts` runs (lowest mse). Empty clusters are re-seeded with the farthest point.
// Throws dq::Error if there are fewer points than k.
KMeansResult kmeans(const Eigen::MatrixXd& x, int k, Rng& rng, int restarts = 4, int max_iter = 100);

// Number of distinct rows (exact equality).
int64_t count_distinct_rows(const Eigen::MatrixXd& x, int64_t stop_at = -1);

}  // namespace dq::quant
