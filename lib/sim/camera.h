// dq/sim: virtual RGB-D cameras. MuJoCo's own renderer, offscreen on the CPU through EGL's
// surfaceless Mesa platform (llvmpipe), no display needed; mj_ray ray casting as a fallback
// (depth only, color from the hit geom's material with Lambert shading).
//
// Conventions match a RealSense: color BGR 8-bit, depth uint16 in depth units of
// depth_scale metres (0.001 = mm), 0 = no data; pinhole K from the camera's vertical field
// of view; base_T_cam takes points from the optical frame (x right, y down, z forward) to
// the base frame. (MuJoCo cameras look along their -z with y up; we convert.)
#pragma once
#include <mujoco/mujoco.h>

#include <Eigen/Core>
#include <array>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace dq::sim {

struct CameraSpec {
  std::string name;            // episode camera name, e.g. "global_left"
  std::string model = "D415";  // what it imitates
  int width = 640, height = 480;
  double fovy_deg = 42.5;      // D415 color at 640x480: fy ~ 615 px
  bool wrist = false;          // mounted on the hand (the robot's "wrist" camera)
  // Fixed cameras: position and look-at point in the base frame.
  Eigen::Vector3d pos{1.0, -0.45, 0.62}, target{0.48, 0.0, 0.05};
};

// The two global cameras (and optionally the wrist camera) at a resolution.
std::vector<CameraSpec> default_cameras(int width, int height, bool wrist);

// MJCF <camera> element for a fixed camera (wrist cameras are part of the robot body).
std::string camera_xml(const CameraSpec& c, const std::string& mj_name);

struct Intrinsics {
  std::array<double, 9> K{};  // row-major [fx 0 cx; 0 fy cy; 0 0 1]
};
Intrinsics intrinsics(int width, int height, double fovy_deg);
// Optical-frame pose of MuJoCo camera `cam_id` in the base (= world) frame, row-major 4x4.
std::array<double, 16> base_T_cam(const mjData* d, int cam_id);

struct RgbdFrame {
  cv::Mat color;  // CV_8UC3 BGR
  cv::Mat depth;  // CV_16UC1, depth units
};

enum class RenderBackend { kEgl, kRaycast };

class Renderer {
 public:
  // Creates an offscreen context for the model (the model's offscreen buffer must be at
  // least as large as the largest camera). kEgl throws dq::Error if no EGL device works;
  // use make_renderer() to fall back to ray casting automatically.
  Renderer(const mjModel* m, RenderBackend backend, double depth_scale = 0.001);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  RgbdFrame render(mjData* d, int cam_id, int width, int height, double fovy_deg);
  // The same into caller-owned images, reused when their size and type already match (no
  // allocation then: the control loop's capture path).
  void render_into(mjData* d, int cam_id, int width, int height, double fovy_deg, cv::Mat& color, cv::Mat& depth);
  RenderBackend backend() const { return backend_; }

 private:
  struct Egl;
  void render_egl(mjData* d, int cam_id, int width, int height, cv::Mat& color, cv::Mat& depth);
  void render_ray(mjData* d, int cam_id, int width, int height, double fovy_deg, cv::Mat& color, cv::Mat& depth);
  const mjModel* m_;
  RenderBackend backend_;
  double depth_scale_;
  std::unique_ptr<Egl> egl_;
  std::vector<unsigned char> rgb_;
  std::vector<float> zbuf_;
};

// EGL when it works, else ray casting (with a warning).
std::unique_ptr<Renderer> make_renderer(const mjModel* m, bool allow_egl = true);

}  // namespace dq::sim
