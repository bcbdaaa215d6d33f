// Virtual RGB-D cameras: depth in millimetres agrees with the scene geometry through the
// recorded intrinsics K and extrinsics base_T_cam; EGL and ray casting agree.
#include "sim/camera.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "sim/cell.h"

namespace dq::sim {
namespace {

CellOptions small_cams(bool egl) {
  CellOptions o;
  o.cameras = default_cameras(80, 60, false);
  o.allow_egl = egl;
  return o;
}

// Depth (mm) a pinhole with K, base_T_cam sees at pixel (u, v) on the table plane z = 0.
double table_depth_mm(const episode::CameraInfo& ci, double u, double v) {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R(r, c) = ci.base_T_cam[4 * r + c];
    t[r] = ci.base_T_cam[4 * r + 3];
  }
  Eigen::Vector3d ray((u - ci.K[2]) / ci.K[0], (v - ci.K[5]) / ci.K[4], 1.0);  // z = 1
  Eigen::Vector3d w = R * ray;
  double s = -t.z() / w.z();  // t + s w on z = 0; s is the optical-axis depth
  return s * 1000.0;
}

TEST(Camera, IntrinsicsFromFieldOfView) {
  auto in = intrinsics(640, 480, 42.5);
  EXPECT_NEAR(in.K[0], 617.2, 0.5);  // 240 / tan(21.25 deg): like a D415 color camera at 640x480
  EXPECT_DOUBLE_EQ(in.K[0], in.K[4]);
  EXPECT_DOUBLE_EQ(in.K[2], 319.5);
  EXPECT_DOUBLE_EQ(in.K[5], 239.5);
}

TEST(Camera, ExtrinsicsAreOpticalFrameLookingAtTheTarget) {
  Cell cell(SceneSpec{}, small_cams(true));
  auto infos = cell.camera_infos();
  ASSERT_EQ(infos.size(), 2u);
  const auto spec = default_cameras(80, 60, false);
  for (size_t i = 0; i < infos.size(); ++i) {
    const auto& T = infos[i].base_T_cam;
    Eigen::Vector3d z(T[2], T[6], T[10]), y(T[1], T[5], T[9]), pos(T[3], T[7], T[11]);
    EXPECT_NEAR((pos - spec[i].pos).norm(), 0, 1e-6);
    EXPECT_GT(z.dot((spec[i].target - spec[i].pos).normalized()), 0.999);  // z forward
    EXPECT_LT(y.z(), 0);  // y down
  }
}

void check_depth(bool egl) {
  Cell cell(SceneSpec{}, small_cams(egl));
  auto frames = cell.render();
  auto infos = cell.camera_infos();
  ASSERT_EQ(frames.size(), 2u);
  for (size_t i = 0; i < frames.size(); ++i) {
    const auto& f = frames[i];
    ASSERT_EQ(f.color.type(), CV_8UC3);
    ASSERT_EQ(f.depth.type(), CV_16UC1);
    ASSERT_EQ(f.depth.cols, 80);
    // Bottom-row pixels see the bare table top (the robot stands far to the side).
    int checked = 0;
    for (int u : {5, 40, 75}) {
      int v = 55;
      double expect = table_depth_mm(infos[i], u, v);
      double got = f.depth.at<uint16_t>(v, u);
      EXPECT_NEAR(got, expect, 4.0) << "camera " << i << " pixel " << u << "," << v;
      ++checked;
    }
    EXPECT_EQ(checked, 3);
    // Color comes from materials: the table is brownish (R > B in BGR storage).
    cv::Vec3b px = f.color.at<cv::Vec3b>(55, 40);
    EXPECT_GT(px[2], px[0]);
  }
}

TEST(Camera, EglDepthMatchesGeometry) { check_depth(true); }
TEST(Camera, RaycastDepthMatchesGeometry) { check_depth(false); }

}  // namespace
}  // namespace dq::sim
