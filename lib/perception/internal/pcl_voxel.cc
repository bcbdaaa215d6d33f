#include "perception/internal/pcl_voxel.h"

#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

namespace dq::perception::internal {

std::vector<float> voxelize_pcl(const std::vector<float>& in_pts, float voxel_size) {
  pcl::PointCloud<pcl::PointXYZRGB>::Ptr in(new pcl::PointCloud<pcl::PointXYZRGB>);
  const size_t n = in_pts.size() / 6;
  in->resize(n);
  for (size_t i = 0; i < n; ++i) {
    const float* q = &in_pts[6 * i];
    auto& p = (*in)[i];
    p.x = q[0];
    p.y = q[1];
    p.z = q[2];
    p.r = static_cast<uint8_t>(q[3] * 255.0f + 0.5f);
    p.g = static_cast<uint8_t>(q[4] * 255.0f + 0.5f);
    p.b = static_cast<uint8_t>(q[5] * 255.0f + 0.5f);
  }
  pcl::VoxelGrid<pcl::PointXYZRGB> grid;
  grid.setInputCloud(in);
  grid.setLeafSize(voxel_size, voxel_size, voxel_size);
  pcl::PointCloud<pcl::PointXYZRGB> out;
  grid.filter(out);
  std::vector<float> r(out.size() * 6);
  for (size_t i = 0; i < out.size(); ++i) {
    float* q = &r[6 * i];
    q[0] = out[i].x;
    q[1] = out[i].y;
    q[2] = out[i].z;
    q[3] = out[i].r / 255.0f;
    q[4] = out[i].g / 255.0f;
    q[5] = out[i].b / 255.0f;
  }
  return r;
}

}  // namespace dq::perception::internal
