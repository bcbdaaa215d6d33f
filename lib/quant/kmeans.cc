#include "quant/kmeans.h"

#include <algorithm>
#include <limits>
#include <set>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::quant {
namespace {

KMeansResult run_once(const Eigen::MatrixXd& x, int k, Rng& rng, int max_iter) {
  const int64_t n = x.rows();
  const int64_t d = x.cols();
  KMeansResult r;
  r.centers.resize(k, d);
  // k-means++: first center uniform, then proportional to squared distance to the nearest.
  Eigen::VectorXd dist(n);
  int64_t first = static_cast<int64_t>(rng.below(n));
  r.centers.row(0) = x.row(first);
  for (int64_t i = 0; i < n; ++i) dist[i] = (x.row(i) - r.centers.row(0)).squaredNorm();
  for (int c = 1; c < k; ++c) {
    double total = dist.sum();
    int64_t pick = 0;
    if (total <= 0) {
      pick = static_cast<int64_t>(rng.below(n));
    } else {
      double u = rng.uniform() * total, acc = 0;
      pick = n - 1;
      for (int64_t i = 0; i < n; ++i) {
        acc += dist[i];
        if (acc >= u && dist[i] > 0) {
          pick = i;
          break;
        }
      }
    }
    r.centers.row(c) = x.row(pick);
    for (int64_t i = 0; i < n; ++i) dist[i] = std::min(dist[i], (x.row(i) - r.centers.row(c)).squaredNorm());
  }
  r.assignment = Eigen::VectorXi::Constant(n, -1);
  Eigen::VectorXd best(n);
  for (int it = 0; it < max_iter; ++it) {
    bool changed = false;
    for (int64_t i = 0; i < n; ++i) {
      int bc = 0;
      double bd = std::numeric_limits<double>::infinity();
      for (int c = 0; c < k; ++c) {
        double dd = (x.row(i) - r.centers.row(c)).squaredNorm();
        if (dd < bd) {
          bd = dd;
          bc = c;
        }
      }
      best[i] = bd;
      if (r.assignment[i] != bc) {
        r.assignment[i] = bc;
        changed = true;
      }
    }
    r.iterations = it + 1;
    if (!changed && it > 0) break;
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(k, d);
    Eigen::VectorXi cnt = Eigen::VectorXi::Zero(k);
    for (int64_t i = 0; i < n; ++i) {
      sum.row(r.assignment[i]) += x.row(i);
      ++cnt[r.assignment[i]];
    }
    for (int c = 0; c < k; ++c) {
      if (cnt[c] > 0) {
        r.centers.row(c) = sum.row(c) / cnt[c];
      } else {  // empty: move to the point farthest from its center
        int64_t far = 0;
        best.maxCoeff(&far);
        r.centers.row(c) = x.row(far);
        best[far] = 0;
      }
    }
  }
  double s = 0;
  for (int64_t i = 0; i < n; ++i) s += (x.row(i) - r.centers.row(r.assignment[i])).squaredNorm();
  r.mse = s / static_cast<double>(n * d);
  return r;
}

}  // namespace

KMeansResult kmeans(const Eigen::MatrixXd& x, int k, Rng& rng, int restarts, int max_iter) {
  if (k <= 0) throw Error(fmt::format("kmeans: k = {} must be positive", k));
  if (x.rows() < k) throw Error(fmt::format("kmeans: {} points for {} clusters", x.rows(), k));
  KMeansResult best;
  best.mse = std::numeric_limits<double>::infinity();
  for (int r = 0; r < std::max(1, restarts); ++r) {
    KMeansResult res = run_once(x, k, rng, max_iter);
    if (res.mse < best.mse) best = std::move(res);
  }
  return best;
}

int64_t count_distinct_rows(const Eigen::MatrixXd& x, int64_t stop_at) {
  std::set<std::vector<double>> seen;
  std::vector<double> row(x.cols());
  for (int64_t i = 0; i < x.rows(); ++i) {
    for (int64_t j = 0; j < x.cols(); ++j) row[j] = x(i, j);
    seen.insert(row);
    if (stop_at > 0 && static_cast<int64_t>(seen.size()) >= stop_at) break;
  }
  return static_cast<int64_t>(seen.size());
}

}  // namespace dq::quant
