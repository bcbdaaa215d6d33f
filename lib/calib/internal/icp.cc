#include "calib/internal/icp.h"

#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>

namespace dq::calib::internal {

namespace {
pcl::PointCloud<pcl::PointXYZ>::Ptr to_cloud(const std::vector<float>& xyz, float voxel) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr in(new pcl::PointCloud<pcl::PointXYZ>);
  in->resize(xyz.size() / 3);
  for (size_t i = 0; i < in->size(); ++i) (*in)[i] = pcl::PointXYZ(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
  pcl::PointCloud<pcl::PointXYZ>::Ptr out(new pcl::PointCloud<pcl::PointXYZ>);
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(in);
  grid.setLeafSize(voxel, voxel, voxel);
  grid.filter(*out);
  return out;
}
}  // namespace

IcpOut icp(const std::vector<float>& fixed_xyz, const std::vector<float>& moving_xyz, float voxel, double max_dist) {
  IcpOut r;
  auto f = to_cloud(fixed_xyz, voxel), m = to_cloud(moving_xyz, voxel);
  r.fixed_points = static_cast<int>(f->size());
  r.moving_points = static_cast<int>(m->size());
  for (int i = 0; i < 4; ++i) r.T[5 * i] = 1;
  if (f->size() < 10 || m->size() < 10) return r;
  pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
  icp.setInputSource(m);
  icp.setInputTarget(f);
  icp.setMaxCorrespondenceDistance(max_dist);
  icp.setMaximumIterations(100);
  icp.setTransformationEpsilon(1e-12);
  icp.setEuclideanFitnessEpsilon(1e-12);
  pcl::PointCloud<pcl::PointXYZ> aligned;
  icp.align(aligned);
  r.converged = icp.hasConverged();
  r.fitness = icp.getFitnessScore(max_dist * max_dist);  // PCL compares squared distances
  Eigen::Matrix4f T = icp.getFinalTransformation();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) r.T[4 * i + j] = T(i, j);
  return r;
}

}  // namespace dq::calib::internal
