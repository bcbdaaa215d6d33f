// dq/calib internal: point-to-point ICP of two clouds (PCL). The only translation unit with PCL
// templates in lib/calib, compiled at the baseline ISA into its own shared library with hidden symbols.
#pragma once
#include <array>
#include <vector>

namespace dq::calib::internal {

struct IcpOut {
  std::array<double, 16> T{};  // row-major: maps `moving` onto `fixed`
  bool converged = false;
  double fitness = 0;  // mean squared distance of the correspondences (m^2)
  int fixed_points = 0, moving_points = 0;
};

// Clouds as xyz triples (metres); voxel-downsampled by `voxel` m, correspondences within max_dist m.
// (Built into the shared library dq_calib_icp; see lib/calib/CMakeLists.txt.)
__attribute__((visibility("default"))) IcpOut icp(const std::vector<float>& fixed_xyz, const std::vector<float>& moving_xyz, float voxel, double max_dist);

}  // namespace dq::calib::internal
