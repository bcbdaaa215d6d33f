#include "perception/voxel.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "core/error.h"
#include "core/rng.h"
#include "perception/internal/pcl_voxel.h"

namespace dq::perception {
namespace {

PointCloud cloud_of(std::vector<std::array<float, 3>> pts) {
  PointCloud c;
  c.xyz.resize(pts.size(), 3);
  c.rgb.resize(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) {
    c.xyz.row(i) << pts[i][0], pts[i][1], pts[i][2];
    c.rgb.row(i) << 0.1f * i, 0.5f, 1.0f;
  }
  return c;
}

TEST(Voxelize, MeansPerVoxelSortedWithFloorForNegatives) {
  // voxel 0.01: (0.001, 0.002, 0.003) and (0.009, 0.008, 0.001) share voxel (0,0,0);
  // (-0.001, 0, 0) is voxel (-1, 0, 0) (floor, not truncation); (0.05, ...) is (5, 0, 0).
  auto c = cloud_of({{0.001f, 0.002f, 0.003f}, {0.05f, 0.001f, 0.001f}, {0.009f, 0.008f, 0.001f}, {-0.001f, 0.0f, 0.0f}});
  VoxelCloud v = voxelize(c, 0.01f);
  ASSERT_EQ(v.size(), 3);
  EXPECT_EQ(v.coords.row(0), (Eigen::RowVector3i(-1, 0, 0)));
  EXPECT_EQ(v.coords.row(1), (Eigen::RowVector3i(0, 0, 0)));
  EXPECT_EQ(v.coords.row(2), (Eigen::RowVector3i(5, 0, 0)));
  EXPECT_FLOAT_EQ(v.xyz(1, 0), 0.005f);
  EXPECT_FLOAT_EQ(v.xyz(1, 1), 0.005f);
  EXPECT_FLOAT_EQ(v.xyz(1, 2), 0.002f);
  EXPECT_FLOAT_EQ(v.rgb(1, 0), 0.1f);  // mean of 0.0 and 0.2
  EXPECT_THROW(voxelize(c, 0.0f), UsageError);
  EXPECT_THROW(voxelize(cloud_of({{1e9f, 0, 0}}), 0.005f), Error);
}

TEST(Voxelize, OrderIndependentAndAgreesWithPclVoxelGrid) {
  Rng rng(3);
  PointCloud c;
  const int n = 20000;
  c.xyz.resize(n, 3);
  c.rgb.resize(n, 3);
  for (int i = 0; i < n; ++i) {
    c.xyz.row(i) << rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0, 0.2);
    c.rgb.row(i) << 0.5f, 0.5f, 0.5f;
  }
  VoxelCloud a = voxelize(c, 0.02f);
  PointCloud shuffled = c;
  for (int i = n - 1; i > 0; --i) {
    int j = static_cast<int>(rng.below(i + 1));
    shuffled.xyz.row(i).swap(shuffled.xyz.row(j));
  }
  VoxelCloud b = voxelize(shuffled, 0.02f);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.coords, b.coords);
  EXPECT_LT((a.xyz - b.xyz).cwiseAbs().maxCoeff(), 1e-6f);
  // PCL's VoxelGrid: same voxels, same centroids (compared as sorted sets).
  std::vector<float> flat;
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 6; ++k) flat.push_back(k < 3 ? c.xyz(i, k) : c.rgb(i, k - 3));
  std::vector<float> p = internal::voxelize_pcl(flat, 0.02f);
  ASSERT_EQ(static_cast<int64_t>(p.size() / 6), a.size());
  std::vector<std::array<float, 3>> sa(a.size()), sp(a.size());
  for (int64_t i = 0; i < a.size(); ++i) {
    sa[i] = {a.xyz(i, 0), a.xyz(i, 1), a.xyz(i, 2)};
    sp[i] = {p[6 * i], p[6 * i + 1], p[6 * i + 2]};
  }
  std::sort(sa.begin(), sa.end());
  std::sort(sp.begin(), sp.end());
  for (size_t i = 0; i < sa.size(); ++i)
    for (int k = 0; k < 3; ++k) ASSERT_NEAR(sa[i][k], sp[i][k], 1e-5) << i;
}

// The reuse-buffer variant: the same voxels, bit for bit, call after call with one scratch
// (whose hash table starts at the previous call's size), and no reallocation once reserved.
TEST(VoxelizeInto, SameVoxelsAsVoxelizeWithReusedBuffers) {
  Rng rng(11);
  VoxelScratch scratch;
  VoxelArrays out;
  scratch.reserve(20000);
  out.reserve(20000);
  const uint64_t* keys = nullptr;
  const int32_t* coords = out.coords.data();
  for (int n : {20000, 300, 5000, 0, 20000}) {
    PointCloud c;
    c.xyz.resize(n, 3);
    c.rgb.resize(n, 3);
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) {
        c.xyz(i, k) = static_cast<float>(rng.uniform(-0.3, 0.3));
        c.rgb(i, k) = static_cast<float>(rng.uniform(0, 1));
      }
    VoxelCloud ref = voxelize(c, 0.01f);
    voxelize_into(c.xyz.data(), c.rgb.data(), n, 0.01f, &scratch, &out);
    ASSERT_EQ(out.size(), ref.size());
    for (int64_t j = 0; j < ref.size(); ++j)
      for (int k = 0; k < 3; ++k) {
        ASSERT_EQ(out.coords[3 * j + k], ref.coords(j, k));
        ASSERT_EQ(out.xyz[3 * j + k], ref.xyz(j, k));
        ASSERT_EQ(out.rgb[3 * j + k], ref.rgb(j, k));
      }
    if (!keys) keys = scratch.keys.data();
    EXPECT_EQ(scratch.keys.data(), keys) << "hash table reused";
    EXPECT_EQ(out.coords.data(), coords) << "output reused";
  }
  EXPECT_THROW(voxelize_into(nullptr, nullptr, 0, 0.0f, &scratch, &out), UsageError);
}

}  // namespace
}  // namespace dq::perception
