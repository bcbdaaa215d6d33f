// dq/perception: voxel down-sampling. Each occupied voxel (integer coords floor(p / size))
// becomes one point at the mean position and mean colour of the points in it; voxels come out
// sorted by (x, y, z), so the result does not depend on the input order. This is the
// semantics of Open3D's voxel_down_sample, which RISE uses, with floor instead of RISE's
// truncation toward zero when it later computes integer coordinates (which merges the two
// voxels on either side of each axis's zero).
#pragma once
#include <cstdint>
#include <vector>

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

// ---- reuse-buffer variant (control loops) -------------------------------------------------
// The voxeliser's working memory (hash table, per-voxel sums, sort order), kept between calls.
// reserve(max_points) sizes it for that many input points; voxelize_into() then does not
// allocate (it grows the buffers itself, allocating, if a call needs more).
struct VoxelScratch {
  std::vector<uint64_t> keys;
  std::vector<int32_t> slot_of;
  std::vector<uint64_t> slot_key;
  std::vector<float> sums;
  std::vector<int32_t> counts, order;
  size_t table = 1024;  // hash table size the next call starts with (a power of two)
  void reserve(int64_t max_points);
};

// Voxels as flat arrays: coords 3 per voxel, xyz / rgb 3 per voxel (means, as VoxelCloud).
struct VoxelArrays {
  std::vector<int32_t> coords;
  std::vector<float> xyz, rgb;
  int64_t size() const { return static_cast<int64_t>(coords.size() / 3); }
  void reserve(int64_t max_voxels);
};

// voxelize() on points [0, n) of row-major xyz / rgb arrays (3 floats per point), with reused
// buffers; the same voxels, bit for bit, as voxelize() on the same points.
void voxelize_into(const float* xyz, const float* rgb, int64_t n, float voxel_size, VoxelScratch* scratch,
                   VoxelArrays* out);

}  // namespace dq::perception
