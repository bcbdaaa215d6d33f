// dq/calib internal: point-to-point ICP of two clouds.
//
// Own implementation (voxel downsampling, a hash grid for the nearest neighbours, Kabsch per
// iteration), not PCL's: PCL's ICP templates would have to be compiled at the baseline ISA (Debian's
// PCL ABI), and such a translation unit defines Eigen's out-of-line helpers (aligned_malloc without
// 32-byte alignment) that can win the static link over dq's -march=native copies; in a shared
// library with hidden symbols instead, its inlined Eigen allocations mix with PCL's interposed ones
// (seen: "double free or corruption" freeing a PointCloud in the dq binary). See lib/calib/CMakeLists.txt.
#pragma once
#include <array>
#include <vector>

namespace dq::calib::internal {

struct IcpOut {
  std::array<double, 16> T{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};  // row-major: moving -> fixed
  bool converged = false;
  double fitness = 0;  // mean squared distance of the correspondences (m^2)
  int fixed_points = 0, moving_points = 0, iterations = 0, pairs = 0;
};

// Clouds as xyz triples (metres); voxel-downsampled by `voxel` m (one mean point per voxel),
// correspondences within max_dist m.
IcpOut icp(const std::vector<float>& fixed_xyz, const std::vector<float>& moving_xyz, float voxel, double max_dist,
           int max_iterations = 60);

}  // namespace dq::calib::internal
