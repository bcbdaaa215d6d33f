// Test helper: exact depth images of the plane z = 0 (the table) rendered by ray casting from a
// camera with a known pose, so back-projected points can be checked against the plane.
#pragma once
#include <cmath>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "data_formats/episode.h"

namespace dq::perception::testing {

// A camera at `eye` looking at `target` (z up world), with a pinhole K for w x h.
inline episode::CameraInfo look_at_camera(const std::string& name, Eigen::Vector3d eye, Eigen::Vector3d target, int w,
                                          int h) {
  episode::CameraInfo c;
  c.name = name;
  c.width = w;
  c.height = h;
  c.K = {0.9 * w, 0, w / 2.0 - 0.5, 0, 0.9 * w, h / 2.0 - 0.5, 0, 0, 1};
  Eigen::Vector3d z = (target - eye).normalized();           // optical axis
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();  // right
  Eigen::Vector3d y = z.cross(x);                            // down
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 1>(0, 0) = x;
  T.block<3, 1>(0, 1) = y;
  T.block<3, 1>(0, 2) = z;
  T.block<3, 1>(0, 3) = eye;
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) c.base_T_cam[r * 4 + k] = T(r, k);
  return c;
}

// Depth (mm) of the plane z = 0 seen by camera c; colour encodes the pixel position.
inline void render_plane(const episode::CameraInfo& c, cv::Mat* depth, cv::Mat* color) {
  Eigen::Matrix4d T;
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) T(r, k) = c.base_T_cam[r * 4 + k];
  depth->create(c.height, c.width, CV_16UC1);
  color->create(c.height, c.width, CV_8UC3);
  for (int v = 0; v < c.height; ++v)
    for (int u = 0; u < c.width; ++u) {
      Eigen::Vector3d ray_cam((u - c.K[2]) / c.K[0], (v - c.K[5]) / c.K[4], 1.0);  // z = 1
      Eigen::Vector3d ray = T.block<3, 3>(0, 0) * ray_cam, o = T.block<3, 1>(0, 3);
      double s = ray.z() < -1e-9 ? -o.z() / ray.z() : -1;  // depth along the optical axis
      depth->at<uint16_t>(v, u) = s > 0 && s < 60 ? static_cast<uint16_t>(std::lround(s * 1000)) : 0;
      color->at<cv::Vec3b>(v, u) = cv::Vec3b(10, static_cast<uint8_t>(v), static_cast<uint8_t>(u));
    }
}

}  // namespace dq::perception::testing
