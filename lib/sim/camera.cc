#include "sim/camera.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>

#include "core/error.h"
#include "core/log.h"

namespace dq::sim {

std::vector<CameraSpec> default_cameras(int width, int height, bool wrist) {
  std::vector<CameraSpec> v(2);
  // Two D415s on tripods opposite the robot, looking back at the workspace from both sides,
  // 0.7-0.95 m from the objects (inside RISE's 1 m camera-frame crop).
  v[0].name = "global_left";
  v[0].pos = {0.98, 0.42, 0.56};
  v[0].target = {0.47, 0.0, 0.06};
  v[1].name = "global_right";
  v[1].pos = {0.98, -0.42, 0.56};
  v[1].target = {0.47, 0.0, 0.06};
  for (auto& c : v) {
    c.width = width;
    c.height = height;
  }
  if (wrist) {
    CameraSpec w;
    w.name = "wrist";
    w.model = "D435";
    w.wrist = true;
    w.width = width;
    w.height = height;
    w.fovy_deg = 58;  // D435 depth: ~58 deg vertical
    v.push_back(w);
  }
  return v;
}

std::string camera_xml(const CameraSpec& c, const std::string& mj_name) {
  Eigen::Vector3d f = (c.target - c.pos).normalized();
  Eigen::Vector3d up(0, 0, 1);
  Eigen::Vector3d x = f.cross(up).normalized();
  Eigen::Vector3d y = x.cross(f);
  return fmt::format(
      "    <camera name=\"{}\" mode=\"fixed\" pos=\"{:.5f} {:.5f} {:.5f}\" xyaxes=\"{:.6f} {:.6f} {:.6f} {:.6f} "
      "{:.6f} {:.6f}\" fovy=\"{:.4f}\"/>\n",
      mj_name, c.pos.x(), c.pos.y(), c.pos.z(), x.x(), x.y(), x.z(), y.x(), y.y(), y.z(), c.fovy_deg);
}

Intrinsics intrinsics(int width, int height, double fovy_deg) {
  // OpenGL's symmetric frustum: the principal point is the image centre; with pixel centres
  // at integer coordinates (OpenCV), that is ((w-1)/2, (h-1)/2). Square pixels.
  double f = 0.5 * height / std::tan(0.5 * fovy_deg * std::numbers::pi / 180.0);
  Intrinsics in;
  in.K = {f, 0, (width - 1) / 2.0, 0, f, (height - 1) / 2.0, 0, 0, 1};
  return in;
}

std::array<double, 16> base_T_cam(const mjData* d, int cam_id) {
  Eigen::Matrix3d Rmj = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(d->cam_xmat + 9 * cam_id);
  // MuJoCo camera: x right, y up, looking along -z. Optical: x right, y down, z forward.
  Eigen::Matrix3d R = Rmj * Eigen::Vector3d(1, -1, -1).asDiagonal();
  std::array<double, 16> T{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) T[4 * r + c] = R(r, c);
    T[4 * r + 3] = d->cam_xpos[3 * cam_id + r];
  }
  T[15] = 1;
  return T;
}

// ---- EGL offscreen context ------------------------------------------------------------
struct Renderer::Egl {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  mjvScene scn;
  mjvOption opt;
  mjrContext con;
  bool scene_made = false, con_made = false;

  void make_current() {
    if (eglGetCurrentContext() != context)
      if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context))
        throw dq::Error(fmt::format("eglMakeCurrent failed (0x{:x})", eglGetError()));
  }

  explicit Egl(const mjModel* m) {
    auto get_display =
        reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
    if (!get_display) throw dq::Error("EGL: eglGetPlatformDisplayEXT is unavailable");
    display = get_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    if (display == EGL_NO_DISPLAY) throw dq::Error("EGL: no surfaceless Mesa display");
    EGLint major = 0, minor = 0;
    if (!eglInitialize(display, &major, &minor))
      throw dq::Error(fmt::format("EGL: eglInitialize failed (0x{:x})", eglGetError()));
    const EGLint attribs[] = {EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT,
                              EGL_RED_SIZE, 8, EGL_GREEN_SIZE, 8, EGL_BLUE_SIZE, 8, EGL_ALPHA_SIZE, 8,
                              EGL_DEPTH_SIZE, 24, EGL_NONE};
    EGLConfig config;
    EGLint n = 0;
    if (!eglChooseConfig(display, attribs, &config, 1, &n) || n < 1)
      throw dq::Error("EGL: no pbuffer/OpenGL config");
    if (!eglBindAPI(EGL_OPENGL_API)) throw dq::Error("EGL: eglBindAPI(OpenGL) failed");
    context = eglCreateContext(display, config, EGL_NO_CONTEXT, nullptr);
    if (context == EGL_NO_CONTEXT) throw dq::Error(fmt::format("EGL: eglCreateContext failed (0x{:x})", eglGetError()));
    make_current();
    mjv_defaultScene(&scn);
    mjv_makeScene(m, &scn, 4000);
    scene_made = true;
    mjv_defaultOption(&opt);
    mjr_defaultContext(&con);
    mjr_makeContext(m, &con, mjFONTSCALE_50);
    con_made = true;
    mjr_setBuffer(mjFB_OFFSCREEN, &con);
    if (con.currentBuffer != mjFB_OFFSCREEN) throw dq::Error("MuJoCo: offscreen framebuffer unavailable");
    scn.flags[mjRND_SHADOW] = 0;
    scn.flags[mjRND_REFLECTION] = 0;
    scn.flags[mjRND_SKYBOX] = 0;
  }
  ~Egl() {
    if (context != EGL_NO_CONTEXT) {
      eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context);
      if (con_made) mjr_freeContext(&con);
      if (scene_made) mjv_freeScene(&scn);
      eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
      eglDestroyContext(display, context);
    }
    if (display != EGL_NO_DISPLAY) eglTerminate(display);
  }
};

Renderer::Renderer(const mjModel* m, RenderBackend backend, double depth_scale)
    : m_(m), backend_(backend), depth_scale_(depth_scale) {
  if (backend_ == RenderBackend::kEgl) egl_ = std::make_unique<Egl>(m);
}

Renderer::~Renderer() = default;

RgbdFrame Renderer::render(mjData* d, int cam_id, int width, int height, double fovy_deg) {
  RgbdFrame f;
  render_into(d, cam_id, width, height, fovy_deg, f.color, f.depth);
  return f;
}

void Renderer::render_into(mjData* d, int cam_id, int width, int height, double fovy_deg, cv::Mat& color, cv::Mat& depth) {
  if (cam_id < 0 || cam_id >= m_->ncam) throw dq::Error(fmt::format("no camera with id {}", cam_id));
  if (backend_ == RenderBackend::kEgl)
    render_egl(d, cam_id, width, height, color, depth);
  else
    render_ray(d, cam_id, width, height, fovy_deg, color, depth);
}

namespace {
// Depth-buffer value -> metres along the optical axis, then to depth units.
inline uint16_t to_units(double z_m, double scale) {
  double u = std::round(z_m / scale);
  if (!(u > 0) || u > 65535) return 0;  // RealSense: 0 = no data
  return static_cast<uint16_t>(u);
}
}  // namespace

void Renderer::render_egl(mjData* d, int cam_id, int width, int height, cv::Mat& color, cv::Mat& depth) {
  if (width > m_->vis.global.offwidth || height > m_->vis.global.offheight)
    throw dq::Error(fmt::format("camera {}x{} exceeds the offscreen buffer {}x{}", width, height,
                                m_->vis.global.offwidth, m_->vis.global.offheight));
  egl_->make_current();
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FIXED;
  cam.fixedcamid = cam_id;
  mjv_updateScene(m_, d, &egl_->opt, nullptr, &cam, mjCAT_ALL, &egl_->scn);
  mjrRect vp = {0, 0, width, height};
  mjr_render(vp, &egl_->scn, &egl_->con);
  rgb_.resize(size_t(3) * width * height);
  zbuf_.resize(size_t(width) * height);
  mjr_readPixels(rgb_.data(), zbuf_.data(), vp, &egl_->con);
  const double extent = m_->stat.extent;
  const double znear = m_->vis.map.znear * extent, zfar = m_->vis.map.zfar * extent;
  color.create(height, width, CV_8UC3);  // no-op when already that size and type
  depth.create(height, width, CV_16UC1);
  for (int r = 0; r < height; ++r) {
    const int src = height - 1 - r;  // OpenGL rows run bottom-up
    const unsigned char* s = rgb_.data() + size_t(3) * width * src;
    const float* z = zbuf_.data() + size_t(width) * src;
    auto* c = color.ptr<unsigned char>(r);
    auto* dd = depth.ptr<uint16_t>(r);
    for (int x = 0; x < width; ++x) {
      c[3 * x + 0] = s[3 * x + 2];
      c[3 * x + 1] = s[3 * x + 1];
      c[3 * x + 2] = s[3 * x + 0];
      double zb = z[x];
      dd[x] = zb >= 1.0 ? 0 : to_units(znear / (1.0 - zb * (1.0 - znear / zfar)), depth_scale_);
    }
  }
}

void Renderer::render_ray(mjData* d, int cam_id, int width, int height, double fovy_deg, cv::Mat& color, cv::Mat& depth) {
  Intrinsics in = intrinsics(width, height, fovy_deg);
  auto T = base_T_cam(d, cam_id);
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = T[4 * r + c];
  const mjtNum pnt[3] = {T[3], T[7], T[11]};
  const mjtByte groups[mjNGROUP] = {1, 1, 1, 0, 0, 0};
  color.create(height, width, CV_8UC3);  // no-op when already that size and type
  depth.create(height, width, CV_16UC1);
  for (int r = 0; r < height; ++r) {
    auto* c = color.ptr<unsigned char>(r);
    auto* dd = depth.ptr<uint16_t>(r);
    for (int x = 0; x < width; ++x) {
      Eigen::Vector3d ray((x - in.K[2]) / in.K[0], (r - in.K[5]) / in.K[4], 1.0);
      double norm = ray.norm();
      Eigen::Vector3d w = R * (ray / norm);
      mjtNum vec[3] = {w.x(), w.y(), w.z()};
      int geom = -1;
      mjtNum dist = mj_ray(m_, d, pnt, vec, groups, 1, -1, &geom);
      if (geom < 0 || dist < 0) {
        dd[x] = 0;
        c[3 * x] = c[3 * x + 1] = c[3 * x + 2] = 40;
        continue;
      }
      dd[x] = to_units(dist / norm, depth_scale_);  // z = distance * cos(angle off axis)
      const float* rgba = m_->geom_matid[geom] >= 0 ? m_->mat_rgba + 4 * m_->geom_matid[geom]
                                                    : m_->geom_rgba + 4 * geom;
      double shade = std::clamp(1.1 - 0.25 * dist, 0.4, 1.0);
      c[3 * x + 0] = static_cast<unsigned char>(std::clamp(255.0 * rgba[2] * shade, 0.0, 255.0));
      c[3 * x + 1] = static_cast<unsigned char>(std::clamp(255.0 * rgba[1] * shade, 0.0, 255.0));
      c[3 * x + 2] = static_cast<unsigned char>(std::clamp(255.0 * rgba[0] * shade, 0.0, 255.0));
    }
  }
}

std::unique_ptr<Renderer> make_renderer(const mjModel* m, bool allow_egl) {
  if (allow_egl) {
    try {
      return std::make_unique<Renderer>(m, RenderBackend::kEgl);
    } catch (const dq::Error& e) {
      dq::log::warn("offscreen EGL rendering unavailable ({}); falling back to mj_ray ray casting", e.what());
    }
  }
  return std::make_unique<Renderer>(m, RenderBackend::kRaycast);
}

}  // namespace dq::sim
