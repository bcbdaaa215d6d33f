#include "calib/capture.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <optional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/internal/geometry.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/rng.h"
#include "sim/cell.h"

namespace dq::calib {

namespace stdfs = std::filesystem;
using internal::Iso;
using json = nlohmann::json;

namespace internal {
Iso mean_pose(const std::vector<Iso>& poses) {
  DQ_CHECK(!poses.empty());
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (const auto& p : poses) {
    S += p.linear();
    t += p.translation();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  Iso r = Iso::Identity();
  r.linear() = svd.matrixU() * D * svd.matrixV().transpose();
  r.translation() = t / double(poses.size());
  return r;
}
}  // namespace internal

std::string Capture::color_path(int view, const std::string& camera) const {
  return (stdfs::path(dir) / "views" / fmt::format("{:03d}", view) / (camera + ".color.png")).string();
}
std::string Capture::depth_path(int view, const std::string& camera) const {
  return (stdfs::path(dir) / "views" / fmt::format("{:03d}", view) / (camera + ".depth.png")).string();
}

json mat4_json(const Mat4& T) { return json(T); }  // flat, row-major (as episode CameraInfo::base_T_cam)

Mat4 mat4_from_json(const json& j, const std::string& where) {
  Mat4 T{};
  if (j.is_array() && j.size() == 16) {
    for (int i = 0; i < 16; ++i) T[i] = j[i].get<double>();
  } else if (j.is_array() && j.size() == 4) {
    for (int r = 0; r < 4; ++r) {
      if (!j[r].is_array() || j[r].size() != 4) throw dq::Error(where, "a 4x4 transform must be 16 numbers (row-major) or 4 rows of 4");
      for (int c = 0; c < 4; ++c) T[4 * r + c] = j[r][c].get<double>();
    }
  } else {
    throw dq::Error(where, "a 4x4 transform must be 16 numbers (row-major) or 4 rows of 4");
  }
  Eigen::Matrix3d R = internal::to_iso(T).linear();
  double orth = (R * R.transpose() - Eigen::Matrix3d::Identity()).norm();
  // The last row within rounding of 0 0 0 1 (a product of transforms written as computed can hold
  // 0.9999999999999998), then made exact.
  const double last = std::max({std::abs(T[12]), std::abs(T[13]), std::abs(T[14]), std::abs(T[15] - 1)});
  if (orth > 1e-6 || std::abs(R.determinant() - 1) > 1e-6 || last > 1e-9)
    throw dq::Error(where, fmt::format("not a rigid transform (|R R^T - I| = {:.3g}, det R = {:.6f}, last row {} {} {} {})",
                                       orth, R.determinant(), T[12], T[13], T[14], T[15]));
  T[12] = T[13] = T[14] = 0;
  T[15] = 1;
  return T;
}

namespace {

template <class T, size_t N>
std::array<T, N> arr(const json& j, const std::string& where, const char* what) {
  if (!j.is_array() || j.size() != N) throw dq::Error(where, fmt::format("{}: expected {} numbers", what, N));
  std::array<T, N> a{};
  for (size_t i = 0; i < N; ++i) a[i] = j[i].get<T>();
  return a;
}

}  // namespace

void save_capture_json(const Capture& c) {
  json cams = json::array();
  for (const auto& k : c.cameras)
    cams.push_back({{"name", k.name},
                    {"serial", k.serial},
                    {"model", k.model},
                    {"width", k.width},
                    {"height", k.height},
                    {"K", k.K},
                    {"distortion", k.distortion},
                    {"depth_scale", k.depth_scale},
                    {"mount", k.on_tcp ? "tcp" : "fixed"}});
  json views = json::array();
  for (const auto& v : c.views)
    views.push_back({{"index", v.index}, {"stamp", v.stamp}, {"tcp", v.tcp}, {"base_T_tcp", mat4_json(v.base_T_tcp)}});
  json j = {{"format", "dq-calib-capture"},
            {"version", 1},
            {"backend", c.backend},
            {"board", to_json(c.board)},
            {"board_mount", c.board_mount},
            {"cameras", cams},
            {"views", views},
            {"noise", {{"px", c.noise_px}, {"depth_m", c.noise_depth_m}}},
            {"seed", c.seed}};
  fs::atomic_write(stdfs::path(c.dir) / "capture.json", j.dump(2) + "\n");
}

Capture load_capture(const std::string& dir) {
  const std::string path = (stdfs::path(dir) / "capture.json").string();
  if (!stdfs::is_directory(dir)) throw dq::Error(dir, "no such capture folder");
  if (!stdfs::exists(path)) throw dq::Error(dir, "not a calibration capture (no capture.json; run dq calibrate capture)");
  json j;
  try {
    j = json::parse(fs::read_file(path));
  } catch (const json::exception& e) {
    throw dq::Error(path, std::string("invalid JSON: ") + e.what());
  }
  Capture c;
  c.dir = dir;
  try {
    if (j.value("format", "") != "dq-calib-capture")
      throw dq::Error(path, fmt::format("format '{}', expected 'dq-calib-capture'", j.value("format", "")));
    if (j.value("version", 0) != 1) throw dq::Error(path, fmt::format("version {}: only 1 is known", j.value("version", 0)));
    c.backend = j.at("backend").get<std::string>();
    c.board = board_from_json(j.at("board"), path);
    c.board_mount = j.value("board_mount", "table");
    if (c.board_mount != "table" && c.board_mount != "hand")
      throw dq::Error(path, fmt::format("board_mount '{}': expected 'table' (a static board) or 'hand' (held by the "
                                        "robot)", c.board_mount));
    for (const auto& k : j.at("cameras")) {
      CaptureCamera cc;
      cc.name = k.at("name").get<std::string>();
      cc.serial = k.at("serial").get<std::string>();
      cc.model = k.value("model", "");
      cc.width = k.at("width").get<int>();
      cc.height = k.at("height").get<int>();
      cc.K = arr<double, 9>(k.at("K"), path, "K");
      cc.distortion = k.value("distortion", std::vector<double>{});
      cc.depth_scale = k.value("depth_scale", 0.001);
      std::string mount = k.at("mount").get<std::string>();
      if (mount != "tcp" && mount != "fixed")
        throw dq::Error(path, fmt::format("camera '{}': mount '{}', expected 'fixed' or 'tcp'", cc.name, mount));
      cc.on_tcp = mount == "tcp";
      if (cc.width <= 0 || cc.height <= 0 || !(cc.K[0] > 0) || !(cc.K[4] > 0))
        throw dq::Error(path, fmt::format("camera '{}': invalid size {}x{} or focal length {} {}", cc.name, cc.width,
                                          cc.height, cc.K[0], cc.K[4]));
      c.cameras.push_back(cc);
    }
    for (const auto& v : j.at("views")) {
      CaptureView cv;
      cv.index = v.at("index").get<int>();
      cv.stamp = v.value("stamp", 0.0);
      cv.tcp = arr<double, 7>(v.at("tcp"), path, "tcp");
      cv.base_T_tcp = mat4_from_json(v.at("base_T_tcp"), fmt::format("{}: view {}", path, cv.index));
      c.views.push_back(cv);
    }
    c.noise_px = j.value("noise", json::object()).value("px", 0.0);
    c.noise_depth_m = j.value("noise", json::object()).value("depth_m", 0.0);
    c.seed = j.value("seed", uint64_t{0});
  } catch (const json::exception& e) {
    throw dq::Error(path, e.what());
  }
  if (c.cameras.empty()) throw dq::Error(path, "no cameras");
  if (c.board_mount == "hand")
    for (const auto& k : c.cameras)
      if (k.on_tcp)
        throw dq::Error(path, fmt::format("camera '{}' is on the TCP and the board is held in the hand: the two move "
                                          "together, so the camera cannot be calibrated from this capture (capture "
                                          "with the board on the table for it)", k.name));
  return c;
}

void save_truth(const std::string& dir, const Truth& t) {
  json fixed = json::object(), tcp = json::object();
  for (const auto& [k, v] : t.base_T_cam) fixed[k] = mat4_json(v);
  for (const auto& [k, v] : t.tcp_T_cam) tcp[k] = mat4_json(v);
  json j = {{"format", "dq-calib-truth"},
            {"version", 1},
            {"note", "simulation ground truth: base_T_cam of fixed cameras, tcp_T_cam of cameras on the TCP, "
                     "base_T_board of the board plane geom on the table or tcp_T_board of the one held in the hand (its "
                     "centre; the ChArUco frame differs by a fixed offset; the unused one is the identity)"},
            {"base_T_cam", fixed},
            {"tcp_T_cam", tcp},
            {"base_T_board_plane", mat4_json(t.base_T_board)},
            {"tcp_T_board_plane", mat4_json(t.tcp_T_board)}};
  fs::atomic_write(stdfs::path(dir) / "truth.json", j.dump(2) + "\n");
}

std::optional<Truth> load_truth(const std::string& dir) {
  const std::string path = (stdfs::path(dir) / "truth.json").string();
  if (!stdfs::exists(path)) return std::nullopt;
  Truth t;
  try {
    json j = json::parse(fs::read_file(path));
    for (const auto& [k, v] : j.at("base_T_cam").items()) t.base_T_cam[k] = mat4_from_json(v, path);
    for (const auto& [k, v] : j.at("tcp_T_cam").items()) t.tcp_T_cam[k] = mat4_from_json(v, path);
    t.base_T_board = mat4_from_json(j.at("base_T_board_plane"), path);
    if (j.contains("tcp_T_board_plane")) t.tcp_T_board = mat4_from_json(j.at("tcp_T_board_plane"), path);
  } catch (const json::exception& e) {
    throw dq::Error(path, e.what());
  }
  return t;
}

// ---- simulation ------------------------------------------------------------------------------
namespace {

constexpr int kPxPerSquare = 128, kMarginPx = 64;
constexpr const char* kTexture = "dq_charuco";

// The board plane on the table: centre, yaw (rad) about z. Inside the global cameras' view.
const Eigen::Vector3d kBoardCentre(0.50, 0.0, 0.0008);
constexpr double kBoardYaw = M_PI / 2;

// The board held in the hand: its plane faces out of the palm (plane +z = the hand's +x), its
// x axis along the fingers, 9 cm in front of the palm (clear of the open thumb and fingers).
Iso tcp_T_hand_board() {
  Iso T = Iso::Identity();
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d::UnitZ();
  R.col(1) = -Eigen::Vector3d::UnitY();
  R.col(2) = Eigen::Vector3d::UnitX();
  T.linear() = R;
  T.translation() = Eigen::Vector3d(0.102, -0.006, -0.030);  // hand frame (0.150, 0, 0.105); TCP at (0.048, 0.006, 0.135)
  return T;
}

BoardSpec hand_board() {
  BoardSpec b;
  b.squares_x = 5;
  b.squares_y = 4;
  b.square_m = 0.04;
  b.marker_m = 0.03;
  return b;
}

sim::SceneSpec board_scene(const BoardSpec& b, bool with_board, bool in_hand) {
  sim::SceneSpec s;
  if (!with_board) return s;
  const int w = b.squares_x * kPxPerSquare + 2 * kMarginPx, h = b.squares_y * kPxPerSquare + 2 * kMarginPx;
  const double m_per_px = b.square_m / kPxPerSquare;
  s.assets = fmt::format(
      "    <texture name=\"{0}\" type=\"2d\" builtin=\"flat\" width=\"{1}\" height=\"{2}\" rgb1=\"1 1 1\" rgb2=\"1 1 1\"/>\n"
      "    <material name=\"{0}\" texture=\"{0}\" texrepeat=\"1 1\" texuniform=\"false\" specular=\"0\" shininess=\"0\" "
      "reflectance=\"0\"/>\n",
      kTexture, w, h);
  if (in_hand) {
    // A mocap body (MuJoCo allows planes only in static bodies), placed at every view.
    s.worldbody = fmt::format(
        "    <body name=\"calib_board_body\" mocap=\"true\" pos=\"0 0 -1\">\n"
        "      <geom name=\"calib_board\" type=\"plane\" size=\"{:.6f} {:.6f} 0.001\" material=\"{}\" contype=\"0\" "
        "conaffinity=\"0\"/>\n    </body>\n",
        0.5 * w * m_per_px, 0.5 * h * m_per_px, kTexture);
    return s;
  }
  s.worldbody = fmt::format(
      "    <geom name=\"calib_board\" type=\"plane\" size=\"{:.6f} {:.6f} 0.001\" pos=\"{:.5f} {:.5f} {:.5f}\" "
      "euler=\"0 0 {:.6f}\" material=\"{}\" contype=\"0\" conaffinity=\"0\"/>\n",
      0.5 * w * m_per_px, 0.5 * h * m_per_px, kBoardCentre.x(), kBoardCentre.y(), kBoardCentre.z(), kBoardYaw, kTexture);
  return s;
}

// A smooth random displacement field (sigma px at grid nodes every `cell` px), applied by remap.
void warp_noise(cv::Mat& img, double sigma, Rng& rng) {
  const int cell = 24;
  const int gw = img.cols / cell + 2, gh = img.rows / cell + 2;
  cv::Mat dx(gh, gw, CV_32F), dy(gh, gw, CV_32F);
  for (int r = 0; r < gh; ++r)
    for (int c = 0; c < gw; ++c) {
      dx.at<float>(r, c) = static_cast<float>(rng.normal(0, sigma));
      dy.at<float>(r, c) = static_cast<float>(rng.normal(0, sigma));
    }
  cv::Mat fx, fy;
  cv::resize(dx, fx, cv::Size(gw * cell, gh * cell), 0, 0, cv::INTER_CUBIC);
  cv::resize(dy, fy, cv::Size(gw * cell, gh * cell), 0, 0, cv::INTER_CUBIC);
  cv::Mat mx(img.size(), CV_32F), my(img.size(), CV_32F);
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c) {
      mx.at<float>(r, c) = c + fx.at<float>(r, c);
      my.at<float>(r, c) = r + fy.at<float>(r, c);
    }
  cv::Mat out;
  cv::remap(img, out, mx, my, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  img = out;
}

void depth_noise(cv::Mat& depth, double sigma_m, double scale, Rng& rng) {
  for (int r = 0; r < depth.rows; ++r) {
    auto* d = depth.ptr<uint16_t>(r);
    for (int c = 0; c < depth.cols; ++c) {
      if (d[c] == 0) continue;
      double v = std::round(d[c] + rng.normal(0, sigma_m / scale));
      d[c] = static_cast<uint16_t>(std::clamp(v, 1.0, 65535.0));
    }
  }
}

Iso cam_pose_looking_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Matrix3d& R_ref,
                        double roll) {
  Eigen::Vector3d z = (target - eye).normalized();
  // Minimal rotation taking the reference optical axis onto z, then a roll about z.
  Eigen::Quaterniond align = Eigen::Quaterniond::FromTwoVectors(R_ref.col(2), z);
  Iso T = Iso::Identity();
  T.linear() = Eigen::AngleAxisd(roll, z) * align.toRotationMatrix() * R_ref;
  T.translation() = eye;
  return T;
}

// Do the board's four outer chessboard corners (board plane at base_T_plane) project inside the
// image (with a margin)?
bool board_in_view(const Iso& base_T_cam, const std::array<double, 9>& K, int w, int h, const BoardSpec& b,
                   const Iso& base_T_plane) {
  const double hx = 0.5 * b.width_m(), hy = 0.5 * b.height_m();
  for (double sx : {-1.0, 1.0})
    for (double sy : {-1.0, 1.0}) {
      Eigen::Vector3d p = base_T_cam.inverse() * (base_T_plane * Eigen::Vector3d(sx * hx, sy * hy, 0));
      if (p.z() < 0.05) return false;
      double u = K[0] * p.x() / p.z() + K[2], v = K[4] * p.y() / p.z() + K[5];
      if (u < 15 || v < 15 || u > w - 16 || v > h - 16) return false;
    }
  return true;
}

Iso table_board_plane() {
  Iso P = Iso::Identity();
  P.linear() = Eigen::AngleAxisd(kBoardYaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  P.translation() = kBoardCentre;
  return P;
}

// Does a camera see the front of the board plane at a usable angle (< 70 deg from its normal)?
bool board_faces(const Iso& base_T_cam, const Iso& base_T_plane) {
  Eigen::Vector3d to_cam = (base_T_cam.translation() - base_T_plane.translation()).normalized();
  return to_cam.dot(base_T_plane.linear().col(2)) > std::cos(70.0 * M_PI / 180);
}

// The options checked; the output folder made (its views/ of an earlier capture removed).
void check_options_and_prepare(const SimCaptureOptions& opt) {
  if (opt.out.empty()) throw dq::UsageError("calibration capture: an output folder is required");
  if (opt.views < 1) throw dq::UsageError(fmt::format("calibration capture: views {} must be >= 1", opt.views));
  if (opt.noise_px < 0 || opt.noise_depth_m < 0)
    throw dq::UsageError(fmt::format("noise must be >= 0, got {} px, {} m", opt.noise_px, opt.noise_depth_m));
  if (opt.board_mount != "table" && opt.board_mount != "hand")
    throw dq::UsageError(fmt::format("board mount '{}': table or hand", opt.board_mount));
  if (stdfs::exists(stdfs::path(opt.out) / "capture.json") && !opt.force)
    throw dq::Error(opt.out, "already holds a capture (capture.json); it is replaced only when asked (force)");
  if (stdfs::exists(stdfs::path(opt.out) / "views")) stdfs::remove_all(stdfs::path(opt.out) / "views");
  fs::make_dirs(opt.out);
}

// The cell's cameras: the default ones (the wrist camera unless the board is in the hand), fixed
// ones displaced by opt.camera_offsets, the wrist camera at its own resolution.
sim::CellOptions capture_cell_options(const SimCaptureOptions& opt, bool in_hand) {
  sim::CellOptions co;
  co.cameras = sim::default_cameras(opt.width, opt.height, opt.wrist && !in_hand);
  for (const auto& [name, d] : opt.camera_offsets) {
    bool found = false;
    for (auto& c : co.cameras)
      if (c.name == name && !c.wrist) {
        c.pos += Eigen::Vector3d(d[0], d[1], d[2]);
        c.target += Eigen::Vector3d(d[0], d[1], d[2]);
        found = true;
      }
    if (!found) throw dq::UsageError(fmt::format("camera offset: no fixed camera '{}'", name));
  }
  for (auto& c : co.cameras)
    if (c.wrist) {
      c.width = opt.wrist_width;
      c.height = opt.wrist_height;
    }
  co.allow_egl = opt.allow_egl;
  return co;
}

// The cell's cameras as the capture's; returns the index of the wrist camera (-1: none).
int add_capture_cameras(Capture& cap, const std::vector<episode::CameraInfo>& infos, const sim::CellOptions& co) {
  int wrist_idx = -1;
  for (size_t i = 0; i < infos.size(); ++i) {
    CaptureCamera c;
    c.name = infos[i].name;
    c.serial = infos[i].serial;
    c.model = infos[i].model;
    c.width = infos[i].width;
    c.height = infos[i].height;
    c.K = infos[i].K;
    c.distortion = infos[i].distortion;
    c.depth_scale = infos[i].depth_scale;
    c.on_tcp = co.cameras[i].wrist;
    if (c.on_tcp) wrist_idx = static_cast<int>(i);
    cap.cameras.push_back(c);
  }
  return wrist_idx;
}

// The ground truth the solve is checked against: the fixed cameras' poses, the wrist camera's
// mount, the board's pose (on the table or in the hand).
Truth sim_truth(const std::vector<episode::CameraInfo>& infos, const Capture& cap, int wrist_idx,
                const Iso& tcp_T_cam_nominal, bool in_hand, const Iso& tcp_T_board) {
  Truth truth;
  for (size_t i = 0; i < infos.size(); ++i)
    if (!cap.cameras[i].on_tcp) truth.base_T_cam[infos[i].name] = infos[i].base_T_cam;
  if (wrist_idx >= 0) truth.tcp_T_cam[infos[wrist_idx].name] = internal::to_array(tcp_T_cam_nominal);
  truth.base_T_board = internal::to_array(in_hand ? Iso::Identity() : table_board_plane());
  truth.tcp_T_board = internal::to_array(in_hand ? tcp_T_board : Iso::Identity());
  return truth;
}

// Board in the hand: a random TCP pose that shows the board to every fixed camera (nullopt: a
// pose that does not). The board plane: somewhere in the workspace, its normal towards the
// cameras within 35 deg, rolled about it; with pure translation, the orientation of the first
// reachable view, kept.
std::optional<Iso> board_in_hand_target(Rng& rng, const SimCaptureOptions& opt, const Capture& cap,
                                        const std::vector<episode::CameraInfo>& infos, const std::vector<Iso>& fixed_cams,
                                        const Eigen::Vector3d& cams_mid, const BoardSpec& board, const Iso& tcp_T_board) {
  Eigen::Vector3d c(rng.uniform(0.35, 0.60), rng.uniform(-0.15, 0.15), rng.uniform(0.10, 0.32));
  Eigen::Vector3d look = cams_mid + Eigen::Vector3d(0, rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.3));
  Iso base_T_plane = cam_pose_looking_at(c, look, Eigen::Matrix3d::Identity(), rng.uniform(-0.8, 0.8));
  if (opt.motion == Motion::kTranslation && !cap.views.empty())
    base_T_plane.linear() = (internal::pose_iso(cap.views[0].tcp) * tcp_T_board).linear();
  bool seen = !fixed_cams.empty();
  for (size_t i = 0; i < infos.size(); ++i) {
    if (cap.cameras[i].on_tcp) continue;
    const Iso bc = internal::to_iso(infos[i].base_T_cam);
    seen = seen && board_faces(bc, base_T_plane) &&
           board_in_view(bc, infos[i].K, infos[i].width, infos[i].height, board, base_T_plane);
  }
  if (!seen) return std::nullopt;
  return base_T_plane * tcp_T_board.inverse();
}

// Board on the table: a random TCP pose whose wrist camera (at its nominal mount) sees the whole
// board (nullopt: a pose whose does not); with pure translation, one orientation (fixed_pose) moved.
std::optional<Iso> wrist_camera_target(Rng& rng, const SimCaptureOptions& opt, const Iso& fixed_pose,
                                       const Eigen::Vector3d& centre, const Eigen::Matrix3d& R_ref, int wrist_idx,
                                       const std::vector<episode::CameraInfo>& infos, const BoardSpec& board,
                                       const Iso& tcp_T_cam_nominal) {
  Iso base_T_cam;
  if (opt.motion == Motion::kTranslation) {
    base_T_cam = fixed_pose;
    base_T_cam.translation() += Eigen::Vector3d(rng.uniform(-0.08, 0.08), rng.uniform(-0.10, 0.10), rng.uniform(-0.05, 0.08));
  } else {
    double tilt = rng.uniform(5, 38) * M_PI / 180, az = rng.uniform(0, 2 * M_PI), dist = rng.uniform(0.32, 0.50);
    Eigen::Vector3d dir(std::sin(tilt) * std::cos(az), std::sin(tilt) * std::sin(az), std::cos(tilt));
    Eigen::Vector3d tgt = centre + Eigen::Vector3d(rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0);
    base_T_cam = cam_pose_looking_at(centre + dist * dir, tgt, R_ref, rng.uniform(-0.6, 0.6));
  }
  if (wrist_idx >= 0 && !board_in_view(base_T_cam, infos[wrist_idx].K, infos[wrist_idx].width,
                                        infos[wrist_idx].height, board, table_board_plane()))
    return std::nullopt;
  return base_T_cam * tcp_T_cam_nominal.inverse();
}

// Moves the arm to the TCP pose `target` (IK from home) and lets it settle with the hand in
// `hand`; false when the IK does not reach it or the arm cannot hold it (in contact with the
// table, say).
bool reach_and_hold(sim::Cell& cell, const Iso& target, const std::array<double, sim::kArmDof>& home,
                    const std::array<double, sim::kHandDof>& hand) {
  sim::Pose tp;
  tp.p = target.translation();
  tp.q = Eigen::Quaterniond(target.linear()).normalized();
  sim::IkResult ik = cell.ik().solve(tp, home, home);
  if (!ik.converged || ik.pos_error > 5e-4 || ik.rot_error > 2e-3) return false;
  cell.reset(ik.q, hand, 0.05);  // the arm settles at the pose (servos holding it against gravity)
  // A pose the arm cannot hold (in contact with the table, say) is not a view.
  const Iso got = internal::pose_iso(cell.tcp().to_array());
  if ((got.translation() - target.translation()).norm() > 0.003 ||
      internal::angle_deg(got.linear().transpose() * target.linear()) > 1.0)
    return false;
  return true;
}

// The board in the hand moves with the TCP: its mocap body at the measured TCP pose times tcp_T_board.
void place_hand_board(sim::Cell& cell, int board_mocap, const Iso& base_T_tcp, const Iso& tcp_T_board) {
  const Iso P = base_T_tcp * tcp_T_board;
  const Eigen::Quaterniond q(P.linear());
  mjData* d = cell.data();
  for (int k = 0; k < 3; ++k) d->mocap_pos[3 * board_mocap + k] = P.translation()(k);
  d->mocap_quat[4 * board_mocap + 0] = q.w();
  d->mocap_quat[4 * board_mocap + 1] = q.x();
  d->mocap_quat[4 * board_mocap + 2] = q.y();
  d->mocap_quat[4 * board_mocap + 3] = q.z();
  mj_kinematics(cell.model(), d);
}

// Every camera rendered (noise added as asked) and written into view `index`'s folder.
void write_view_images(sim::Cell& cell, const Capture& cap, int index, const std::vector<episode::CameraInfo>& infos,
                       const SimCaptureOptions& opt, Rng& noise_rng, std::vector<cv::Mat>& color,
                       std::vector<cv::Mat>& depth) {
  const stdfs::path vdir = stdfs::path(opt.out) / "views" / fmt::format("{:03d}", index);
  fs::make_dirs(vdir);
  for (size_t i = 0; i < infos.size(); ++i) {
    cell.render_into(static_cast<int>(i), color[i], depth[i]);
    if (opt.noise_px > 0) warp_noise(color[i], opt.noise_px, noise_rng);
    if (opt.noise_depth_m > 0) depth_noise(depth[i], opt.noise_depth_m, infos[i].depth_scale, noise_rng);
    if (!cv::imwrite(cap.color_path(index, infos[i].name), color[i]))
      throw dq::Error(cap.color_path(index, infos[i].name), "cannot write the image");
    if (!cv::imwrite(cap.depth_path(index, infos[i].name), depth[i]))
      throw dq::Error(cap.depth_path(index, infos[i].name), "cannot write the image");
  }
}

}  // namespace

SimCaptureResult capture_sim(const SimCaptureOptions& opt) {
  check_options_and_prepare(opt);

  const bool in_hand = opt.board_mount == "hand";
  const BoardSpec board = in_hand ? hand_board() : BoardSpec{};
  if (in_hand && opt.wrist) log::info("sim capture: board in the hand: the wrist camera (rigid with it) is not captured");
  const sim::CellOptions co = capture_cell_options(opt, in_hand);
  sim::Cell cell(board_scene(board, opt.board, in_hand), co);
  if (opt.board) {
    cv::Mat grey = board_image(board, kPxPerSquare, kMarginPx), rgb;
    // MuJoCo's texture rows map onto the plane as an image is printed (checked: the board detects;
    // a row-flipped texture would be mirrored and its markers would not decode).
    cv::cvtColor(grey, rgb, cv::COLOR_GRAY2RGB);
    cell.set_texture(kTexture, rgb);
  }
  const int board_mocap = in_hand && opt.board ? cell.model()->body_mocapid[cell.body("calib_board_body")] : -1;

  Capture cap;
  cap.dir = opt.out;
  cap.backend = "sim";
  cap.board = board;
  cap.board_mount = opt.board_mount;
  cap.noise_px = opt.noise_px;
  cap.noise_depth_m = opt.noise_depth_m;
  cap.seed = opt.seed;
  auto infos = cell.camera_infos();
  const int wrist_idx = add_capture_cameras(cap, infos, co);

  // Nominal mount of the wrist camera (the sim's own; a real rig would give it from the CAD) to plan
  // views; the solve does not use it.
  const auto home = sim::arm_home();
  Iso base_T_tcp_home = internal::pose_iso(cell.tcp().to_array());
  Iso tcp_T_cam_nominal = Iso::Identity();
  Eigen::Matrix3d R_ref = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();  // looking down
  if (wrist_idx >= 0) {
    tcp_T_cam_nominal = base_T_tcp_home.inverse() * internal::to_iso(infos[wrist_idx].base_T_cam);
    R_ref = internal::to_iso(infos[wrist_idx].base_T_cam).linear();
  }
  const Iso tcp_T_board = tcp_T_hand_board();
  Truth truth = sim_truth(infos, cap, wrist_idx, tcp_T_cam_nominal, in_hand, tcp_T_board);

  // The hand's posture during the capture. Board on the table: fingers straight, thumb flexed and
  // rotated across the palm, which keeps most of the board in the wrist camera's view (closed
  // fingers curl into it). Board in the hand: the hand open (fingers and thumb behind the board).
  std::array<double, sim::kHandDof> hand{};
  if (!in_hand) {
    const auto& hr = sim::hand_joint_ranges();
    hand[0] = hr[0].hi;  // thumb flexion
    hand[5] = hr[5].hi;  // thumb rotation
  }
  std::vector<Iso> fixed_cams;
  for (size_t i = 0; i < infos.size(); ++i)
    if (!cap.cameras[i].on_tcp) fixed_cams.push_back(internal::to_iso(infos[i].base_T_cam));
  Eigen::Vector3d cams_mid = Eigen::Vector3d::Zero();
  for (const auto& c : fixed_cams) cams_mid += c.translation() / double(fixed_cams.size());

  Rng rng(opt.seed, 0x0ca1b);
  Rng noise_rng(opt.seed, 0x0015e);
  SimCaptureResult res;
  Progress progress("capture", opt.views, "views");
  const Eigen::Vector3d centre = kBoardCentre;
  // Pure translation: one orientation, looking at the board from above at a 20 degree tilt.
  const Iso fixed_pose = cam_pose_looking_at(centre + Eigen::Vector3d(-0.15, 0.0, 0.38), centre, R_ref, 0.0);
  std::vector<cv::Mat> color(infos.size()), depth(infos.size());
  const int max_attempts = 200 * opt.views;
  int attempts = 0;
  while (res.views < opt.views) {
    if (++attempts > max_attempts)
      throw dq::Error(fmt::format("sim capture: found only {} reachable views looking at the board in {} attempts "
                                  "({} wanted)",
                                  res.views, max_attempts, opt.views));
    // The TCP pose to reach.
    const std::optional<Iso> target =
        in_hand ? board_in_hand_target(rng, opt, cap, infos, fixed_cams, cams_mid, board, tcp_T_board)
                : wrist_camera_target(rng, opt, fixed_pose, centre, R_ref, wrist_idx, infos, board, tcp_T_cam_nominal);
    if (!target || !reach_and_hold(cell, *target, home, hand)) {
      ++res.rejected_poses;
      continue;
    }
    CaptureView v;
    v.index = res.views;
    v.stamp = res.views * 1.0;
    v.tcp = cell.tcp().to_array();
    v.base_T_tcp = internal::to_array(internal::pose_iso(v.tcp));
    if (board_mocap >= 0) place_hand_board(cell, board_mocap, internal::pose_iso(v.tcp), tcp_T_board);
    if (wrist_idx >= 0) {
      // The true mount, from the simulated state (identical for every view: the camera is rigid).
      Iso t = internal::pose_iso(v.tcp).inverse() * internal::to_iso(cell.camera_infos()[wrist_idx].base_T_cam);
      Iso prev = internal::to_iso(truth.tcp_T_cam[infos[wrist_idx].name]);
      DQ_CHECK((t.matrix() - prev.matrix()).norm() < 1e-6);
    }
    write_view_images(cell, cap, v.index, infos, opt, noise_rng, color, depth);
    cap.views.push_back(v);
    ++res.views;
    progress.advance();
  }
  progress.finish();
  if (cell.renderer() && cell.renderer()->backend() != sim::RenderBackend::kEgl)
    log::warn("sim capture: rendered by ray casting (no EGL): the board texture is not drawn, no corners will be found");
  save_truth(opt.out, truth);
  save_capture_json(cap);
  return res;
}

}  // namespace dq::calib
