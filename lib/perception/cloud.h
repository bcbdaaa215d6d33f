// dq/perception: RGB-D frames to point clouds in one frame (the robot base by default).
//
// A camera's depth image (uint16, depth units) back-projects through its pinhole intrinsics K
// into the camera's optical frame (x right, y down, z forward), then through base_T_cam into the
// base frame. Clouds of several cameras are concatenated and cropped to a workspace box.
#pragma once
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "data_formats/episode.h"

namespace dq::perception {

using Points = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;

struct PointCloud {
  Points xyz;  // metres
  Points rgb;  // 0..1, RGB order
  int64_t size() const { return xyz.rows(); }
};

struct Box {
  Eigen::Vector3f min{-1e9f, -1e9f, -1e9f}, max{1e9f, 1e9f, 1e9f};
  bool contains(const Eigen::Vector3f& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
};

struct BackprojectOptions {
  int stride = 1;           // use every stride-th pixel in x and y
  float min_depth_m = 0.1f; // closer readings are dropped (and 0 = no reading)
  float max_depth_m = 3.0f;
};

// Points of one camera frame in the camera's optical frame. `color` (CV_8UC3, BGR) may be
// empty (rgb is then zero). Throws dq::Error if the images do not match the camera's size.
PointCloud backproject(const cv::Mat& depth, const cv::Mat& color, const episode::CameraInfo& cam,
                       const BackprojectOptions& opt = {});

// p' = R p + t for a row-major 4x4 transform (as CameraInfo::base_T_cam).
void transform_in_place(PointCloud& cloud, const std::array<double, 16>& T);
Eigen::Matrix4d to_matrix(const std::array<double, 16>& rowmajor);

// Keeps the points inside the box.
PointCloud crop(const PointCloud& cloud, const Box& box);
PointCloud concat(const std::vector<PointCloud>& clouds);

// Live frames (one per camera, as a backend delivers them) merged in the base frame and cropped.
// cameras: indices into frames/infos to use; empty = every camera with depth.
PointCloud frames_cloud(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
                        const Box& workspace, const BackprojectOptions& opt = {}, const std::vector<int>& cameras = {});

// ---- reuse-buffer variant (control loops) -------------------------------------------------
// A point buffer with a fixed capacity: rows [0, n) of xyz/rgb are the points. reserve() is the
// only call that allocates; frames_cloud_into() writes into it without allocating once the
// capacity covers the frames (reserve_for() computes the worst case: every pixel valid).
struct CloudBuffer {
  Points xyz, rgb;  // capacity() rows
  int64_t n = 0;
  int64_t capacity() const { return xyz.rows(); }
  void reserve(int64_t cap);  // grows only; keeps nothing (n = 0)
  // Worst-case point count of these cameras (indices into infos; empty = all with depth).
  static int64_t max_points(const std::vector<episode::CameraInfo>& infos, const BackprojectOptions& opt,
                            const std::vector<int>& cameras = {});
};

// frames_cloud() into a reused buffer: the same points in the same order (per-point float
// arithmetic, so coordinates may differ from frames_cloud()'s matrix product in the last bit).
// cameras must name the cameras explicitly when not empty; the buffer grows if too small (the
// only allocation). Throws like frames_cloud().
void frames_cloud_into(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
                       const Box& workspace, const BackprojectOptions& opt, const std::vector<int>& cameras,
                       CloudBuffer* out);

// All cameras of episode frame i merged in the base frame and cropped (the standard input).
PointCloud episode_cloud(const episode::Episode& ep, int64_t frame, const Box& workspace,
                         const BackprojectOptions& opt = {}, const std::vector<int>& cameras = {});

}  // namespace dq::perception
