// Internal: PCL's VoxelGrid on the same input, for the voxeliser comparison benchmark and test.
// The only translation unit that includes PCL. It is compiled at the baseline ISA to match
// Debian's PCL build, so no Eigen object may cross this interface (Eigen's allocation and
// alignment differ between ISAs): plain arrays only.
#pragma once
#include <cstdint>
#include <vector>

namespace dq::perception::internal {

// xyzrgb: n points as x y z r g b (rgb 0..1). Returns the voxel centroids as x y z r g b.
std::vector<float> voxelize_pcl(const std::vector<float>& xyzrgb, float voxel_size);

}  // namespace dq::perception::internal
