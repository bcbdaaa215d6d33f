#include "calib/internal/icp.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cmath>
#include <cstdint>
#include <limits>
#include <unordered_map>

namespace dq::calib::internal {

namespace {

using Cloud = std::vector<Eigen::Vector3d>;

int64_t cell_key(int64_t x, int64_t y, int64_t z) {
  return ((x & 0x1FFFFF) << 42) | ((y & 0x1FFFFF) << 21) | (z & 0x1FFFFF);
}

Cloud downsample(const std::vector<float>& xyz, double voxel) {
  std::unordered_map<int64_t, std::pair<Eigen::Vector3d, int>> acc;
  for (size_t i = 0; i + 2 < xyz.size(); i += 3) {
    Eigen::Vector3d p(xyz[i], xyz[i + 1], xyz[i + 2]);
    auto [it, fresh] = acc.try_emplace(cell_key(std::llround(std::floor(p.x() / voxel)),
                                                std::llround(std::floor(p.y() / voxel)),
                                                std::llround(std::floor(p.z() / voxel))),
                                       Eigen::Vector3d::Zero(), 0);
    auto& a = it->second;
    a.first += p;
    a.second += 1;
  }
  Cloud out;
  out.reserve(acc.size());
  for (auto& [k, a] : acc) out.push_back(a.first / a.second);
  return out;
}

class Grid {
 public:
  Grid(const Cloud& pts, double cell) : pts_(pts), cell_(cell) {
    for (size_t i = 0; i < pts.size(); ++i) cells_[key(pts[i])].push_back(static_cast<int>(i));
  }
  // Index of the nearest point within max_dist (<= cell), or -1.
  int nearest(const Eigen::Vector3d& q, double max_dist, double* d2_out) const {
    const int64_t cx = std::llround(std::floor(q.x() / cell_)), cy = std::llround(std::floor(q.y() / cell_)),
                  cz = std::llround(std::floor(q.z() / cell_));
    double best = max_dist * max_dist;
    int bi = -1;
    for (int64_t dx = -1; dx <= 1; ++dx)
      for (int64_t dy = -1; dy <= 1; ++dy)
        for (int64_t dz = -1; dz <= 1; ++dz) {
          auto it = cells_.find(cell_key(cx + dx, cy + dy, cz + dz));
          if (it == cells_.end()) continue;
          for (int i : it->second) {
            double d2 = (pts_[i] - q).squaredNorm();
            if (d2 < best) {
              best = d2;
              bi = i;
            }
          }
        }
    *d2_out = best;
    return bi;
  }

 private:
  int64_t key(const Eigen::Vector3d& p) const {
    return cell_key(std::llround(std::floor(p.x() / cell_)), std::llround(std::floor(p.y() / cell_)),
                    std::llround(std::floor(p.z() / cell_)));
  }
  const Cloud& pts_;
  double cell_;
  std::unordered_map<int64_t, std::vector<int>> cells_;
};

}  // namespace

IcpOut icp(const std::vector<float>& fixed_xyz, const std::vector<float>& moving_xyz, float voxel, double max_dist,
           int max_iterations) {
  IcpOut r;
  const Cloud f = downsample(fixed_xyz, voxel), m = downsample(moving_xyz, voxel);
  r.fixed_points = static_cast<int>(f.size());
  r.moving_points = static_cast<int>(m.size());
  if (f.size() < 10 || m.size() < 10) return r;
  const Grid grid(f, max_dist);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int it = 0; it < max_iterations; ++it) {
    Eigen::Matrix3Xd src(3, m.size()), dst(3, m.size());
    int n = 0;
    double ss = 0;
    for (const auto& p : m) {
      Eigen::Vector3d q = T * p;
      double d2;
      int j = grid.nearest(q, max_dist, &d2);
      if (j < 0) continue;
      src.col(n) = q;
      dst.col(n) = f[j];
      ss += d2;
      ++n;
    }
    r.iterations = it + 1;
    r.pairs = n;
    if (n < 10) return r;
    r.fitness = ss / n;
    // Kabsch: the rigid motion taking src onto dst in the least-squares sense.
    Eigen::Vector3d cs = src.leftCols(n).rowwise().mean(), cd = dst.leftCols(n).rowwise().mean();
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    for (int k = 0; k < n; ++k) H += (src.col(k) - cs) * (dst.col(k) - cd).transpose();
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
    S(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
    Eigen::Isometry3d dT = Eigen::Isometry3d::Identity();
    dT.linear() = svd.matrixV() * S * svd.matrixU().transpose();
    dT.translation() = cd - dT.linear() * cs;
    T = dT * T;
    const double dt = dT.translation().norm(), da = Eigen::AngleAxisd(dT.linear()).angle();
    if (dt < 1e-7 && da < 1e-8) {
      r.converged = true;
      break;
    }
  }
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) r.T[4 * i + j] = T.matrix()(i, j);
  return r;
}

}  // namespace dq::calib::internal
