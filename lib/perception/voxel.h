// dq/perception: voxel down-sampling. Each occupied voxel (integer coords floor(p / size))
// becomes one point at the mean position and mean colour of the points in it; voxels come out
// sorted by (x, y, z), so the result does not depend on the input order. This is the
// semantics of Open3D's voxel_down_sample, which RISE uses, with floor instead of RISE's
// truncation toward zero when it later computes integer coordinates (which merges the two
// voxels on either side of each axis's zero).
#pragma once
#include <cstdint>

#include <Eigen/Core>

#include "perception/cloud.h"

namespace dq::perception {

using Coords = Eigen::Matrix<int32_t, Eigen::Dynamic, 3, Eigen::RowMajor>;

struct VoxelCloud {
  Coords coords;  // integer voxel coordinates
  Points xyz;     // mean position of the points in each voxel (m)
  Points rgb;     // mean colour, 0..1
  int64_t size() const { return coords.rows(); }
};

// Throws dq::UsageError if voxel_size <= 0, dq::Error if a coordinate overflows the
// +-2^20-voxel range (5 km at 5 mm).
VoxelCloud voxelize(const PointCloud& cloud, float voxel_size);

// Normalises colours with the ImageNet mean and std (RISE's point features): (rgb - mean) / std.
Points imagenet_normalize(const Points& rgb);

}  // namespace dq::perception
