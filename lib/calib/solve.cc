#include "calib/solve.h"

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <fmt/format.h>

#include <algorithm>
#include <memory>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/internal/geometry.h"
#include "calib/internal/reprojection.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/provenance.h"

namespace dq::calib {

namespace stdfs = std::filesystem;
using internal::Iso;
using json = nlohmann::json;

namespace {

cv::Mat cv_K(const std::array<double, 9>& K) {
  cv::Mat m(3, 3, CV_64F);
  for (int i = 0; i < 9; ++i) m.at<double>(i / 3, i % 3) = K[i];
  return m;
}
cv::Mat cv_D(const std::vector<double>& d) { return d.empty() ? cv::Mat::zeros(1, 5, CV_64F) : cv::Mat(d).clone().reshape(1, 1); }

Iso from_rt(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Iso T = Iso::Identity();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) T.linear()(i, j) = R.at<double>(i, j);
    T.translation()(i) = tvec.at<double>(i);
  }
  return T;
}

internal::Pinhole pinhole(const CaptureCamera& c) {
  internal::Pinhole p;
  p.fx = c.K[0];
  p.fy = c.K[4];
  p.cx = c.K[2];
  p.cy = c.K[5];
  for (size_t i = 0; i < std::min<size_t>(5, c.distortion.size()); ++i) p.dist[i] = c.distortion[i];
  if (c.distortion.size() > 5)
    throw dq::Error(fmt::format("camera '{}': {} distortion coefficients; only the 5-term plumb-bob model is supported",
                                c.name, c.distortion.size()));
  return p;
}

Eigen::Vector2d project_point(const internal::Pinhole& c, const Eigen::Vector3d& p) { return internal::project(c, p); }

struct Obs {
  int cam = 0, view = 0, id = 0;
  Eigen::Vector2d uv;
};

std::string utc_stamp() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y%m%dT%H%M%SZ", &tm);
  return buf;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

std::pair<double, double> pose_error(const Mat4& a, const Mat4& b) {
  Iso A = internal::to_iso(a), B = internal::to_iso(b);
  return {1000.0 * (A.translation() - B.translation()).norm(), internal::angle_deg(A.linear().transpose() * B.linear())};
}

void check_rotation_diversity(const std::vector<Mat4>& base_T_tcp, double min_deg, const std::string& camera) {
  // Scatter of the relative rotations' rotation vectors: its eigenvalues say how much rotation there
  // is about the principal axes. Hand-eye needs two non-parallel rotation axes.
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  double max_angle = 0;
  int pairs = 0;
  for (size_t i = 0; i < base_T_tcp.size(); ++i)
    for (size_t j = i + 1; j < base_T_tcp.size(); ++j) {
      Eigen::Matrix3d R = internal::to_iso(base_T_tcp[i]).linear().transpose() * internal::to_iso(base_T_tcp[j]).linear();
      Eigen::AngleAxisd aa(R);
      Eigen::Vector3d w = aa.axis() * aa.angle() * 180.0 / M_PI;
      max_angle = std::max(max_angle, aa.angle() * 180.0 / M_PI);
      S += w * w.transpose();
      ++pairs;
    }
  if (pairs == 0) throw dq::Error(fmt::format("camera '{}': one view is not a motion", camera));
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S / pairs);
  const double second = std::sqrt(std::max(0.0, es.eigenvalues()(1)));  // rms rotation about the 2nd axis (deg)
  if (max_angle < min_deg)
    throw dq::Error(fmt::format(
        "camera '{}': degenerate motion: the TCP rotates at most {:.2f} deg between the {} views (pure translation); "
        "hand-eye calibration needs rotations of >= {:.0f} deg about two non-parallel axes",
        camera, max_angle, base_T_tcp.size(), min_deg));
  if (second < 0.5 * min_deg)
    throw dq::Error(fmt::format(
        "camera '{}': degenerate motion: the TCP rotates about one axis only (rms {:.2f} deg about the second axis, "
        "needs >= {:.1f}); hand-eye calibration needs rotations about two non-parallel axes",
        camera, second, 0.5 * min_deg));
}

Mat4 hand_eye(const std::vector<Mat4>& base_T_tcp, const std::vector<Mat4>& cam_T_board) {
  DQ_CHECK(base_T_tcp.size() == cam_T_board.size());
  std::vector<cv::Mat> Rg, tg, Rt, tt;
  auto split = [](const Mat4& a, std::vector<cv::Mat>& R, std::vector<cv::Mat>& t) {
    cv::Mat r(3, 3, CV_64F), v(3, 1, CV_64F);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) r.at<double>(i, j) = a[4 * i + j];
      v.at<double>(i) = a[4 * i + 3];
    }
    R.push_back(r);
    t.push_back(v);
  };
  for (size_t i = 0; i < base_T_tcp.size(); ++i) {
    split(base_T_tcp[i], Rg, tg);
    split(cam_T_board[i], Rt, tt);
  }
  cv::Mat R, t;
  cv::calibrateHandEye(Rg, tg, Rt, tt, R, t, cv::CALIB_HAND_EYE_PARK);
  Mat4 T{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) T[4 * i + j] = R.at<double>(i, j);
    T[4 * i + 3] = t.at<double>(i);
  }
  T[15] = 1;
  return T;
}

namespace {

// One camera's view of the board: the detection and, with enough corners, the board's pose by PnP.
struct Det {
  Detection d;
  bool ok = false;
  Iso cam_T_board = Iso::Identity();
  double pnp_rms = 0;
};

// The detections of every camera in every view (det[c][v]) and, per camera, the view with the
// most corners (and its image, for the reprojection PNG).
struct Detections {
  std::vector<std::vector<Det>> det;
  std::vector<cv::Mat> best_image;
  std::vector<int> best_view, best_count;
};

// The board's pose in the camera from the detected corners (IPPE, refined iteratively) and the
// PnP's RMS; d.ok stays false when PnP fails.
void board_pose_by_pnp(Det& d, const CaptureCamera& cam, const std::vector<Eigen::Vector3d>& P) {
  std::vector<cv::Point3f> obj;
  for (int id : d.d.ids) obj.emplace_back(P[id].x(), P[id].y(), P[id].z());
  cv::Mat rvec, tvec;
  cv::Mat K = cv_K(cam.K), D = cv_D(cam.distortion);
  bool ok = cv::solvePnP(obj, d.d.corners, K, D, rvec, tvec, false, cv::SOLVEPNP_IPPE);
  if (ok) ok = cv::solvePnP(obj, d.d.corners, K, D, rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
  if (ok) {
    std::vector<cv::Point2f> proj;
    cv::projectPoints(obj, rvec, tvec, K, D, proj);
    double s = 0;
    for (size_t k = 0; k < proj.size(); ++k) s += std::pow(cv::norm(proj[k] - d.d.corners[k]), 2);
    d.pnp_rms = std::sqrt(s / proj.size());
    d.cam_T_board = from_rt(rvec, tvec);
    d.ok = true;
  }
}

// The board detected in every colour image of the capture (checked against the camera's size),
// its pose by PnP where enough corners are seen.
Detections detect_boards(const Capture& cap, const SolveOptions& opt, const std::vector<Eigen::Vector3d>& P) {
  const int ncam = static_cast<int>(cap.cameras.size()), nview = static_cast<int>(cap.views.size());
  Detections D;
  D.det.assign(ncam, std::vector<Det>(nview));
  D.best_image.resize(ncam);
  D.best_view.assign(ncam, -1);
  D.best_count.assign(ncam, 0);
  Progress progress("detect", int64_t(ncam) * nview, "images");
  for (int v = 0; v < nview; ++v)
    for (int c = 0; c < ncam; ++c) {
      const auto& cam = cap.cameras[c];
      const std::string path = cap.color_path(cap.views[v].index, cam.name);
      cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
      if (img.empty()) throw dq::Error(path, "missing or unreadable colour image");
      if (img.cols != cam.width || img.rows != cam.height)
        throw dq::Error(path, fmt::format("image is {}x{}, camera '{}' is {}x{}", img.cols, img.rows, cam.name,
                                          cam.width, cam.height));
      Det& d = D.det[c][v];
      d.d = detect(img, cap.board, cam.K, cam.distortion);
      if (d.d.size() > D.best_count[c]) {
        D.best_count[c] = d.d.size();
        D.best_view[c] = v;
        D.best_image[c] = img;
      }
      if (d.d.size() >= std::max(opt.min_corners, 4)) board_pose_by_pnp(d, cam, P);
      progress.advance();
    }
  return D;
}

// The views each camera saw the board in; throws when a camera cannot be calibrated (never saw
// the board, too few views for hand-eye) or nothing ties the board to the robot base.
std::vector<int> check_cameras(const Capture& cap, const SolveOptions& opt, const Detections& D, bool in_hand) {
  const int ncam = static_cast<int>(cap.cameras.size()), nview = static_cast<int>(cap.views.size());
  std::vector<int> seen(ncam, 0);
  for (int c = 0; c < ncam; ++c)
    for (int v = 0; v < nview; ++v) seen[c] += D.det[c][v].ok;
  int ntcp = 0;
  for (int c = 0; c < ncam; ++c) {
    const auto& cam = cap.cameras[c];
    if (cam.on_tcp) ++ntcp;
    if (seen[c] == 0)
      throw dq::Error(opt.capture,
                      fmt::format("camera '{}' ({}): the board was not seen in any of the {} views (at most {} corners "
                                  "in one image, {} needed)",
                                  cam.name, cam.serial, nview, D.best_count[c], opt.min_corners));
    if ((cam.on_tcp || in_hand) && seen[c] < opt.min_views)
      throw dq::Error(opt.capture, fmt::format("camera '{}' ({}): too few views: the board was seen in {} of {} views, "
                                               "hand-eye calibration needs at least {}",
                                               cam.name, cam.serial, seen[c], nview, opt.min_views));
  }
  if (ntcp == 0 && !in_hand)
    throw dq::Error(opt.capture, "no camera on the TCP: with the board static on the table, a camera on the TCP "
                                 "is what ties the board to the robot base");
  return seen;
}

// The initial camera poses T (base_T_cam or tcp_T_cam) and board pose (base_T_board on the
// table, tcp_T_board in the hand): hand-eye for the cameras on the TCP (or every camera, the
// board in the hand), then the fixed cameras from the board's mean pose.
void initial_poses(const Capture& cap, const SolveOptions& opt, const std::vector<std::vector<Det>>& det, bool in_hand,
                   std::vector<Iso>& T, Iso& board_pose) {
  const int ncam = static_cast<int>(cap.cameras.size()), nview = static_cast<int>(cap.views.size());
  std::vector<Iso> board_estimates;
  if (in_hand) {
    // Eye-to-hand: base_T_cam * cam_T_board_i = base_T_tcp_i * tcp_T_board, which is the eye-in-hand
    // problem with the TCP poses inverted (Park's method solves it the same way).
    for (int c = 0; c < ncam; ++c) {
      std::vector<Mat4> g, gi, t;
      for (int v = 0; v < nview; ++v)
        if (det[c][v].ok) {
          g.push_back(cap.views[v].base_T_tcp);
          gi.push_back(internal::to_array(internal::to_iso(cap.views[v].base_T_tcp).inverse()));
          t.push_back(internal::to_array(det[c][v].cam_T_board));
        }
      check_rotation_diversity(g, opt.min_rotation_deg, cap.cameras[c].name);
      T[c] = internal::to_iso(hand_eye(gi, t));
      for (int v = 0; v < nview; ++v)
        if (det[c][v].ok)
          board_estimates.push_back(internal::to_iso(cap.views[v].base_T_tcp).inverse() * T[c] * det[c][v].cam_T_board);
    }
    board_pose = internal::mean_pose(board_estimates);
  }
  for (int c = 0; c < ncam && !in_hand; ++c) {
    const auto& cam = cap.cameras[c];
    if (!cam.on_tcp) continue;
    std::vector<Mat4> g, t;
    for (int v = 0; v < nview; ++v)
      if (det[c][v].ok) {
        g.push_back(cap.views[v].base_T_tcp);
        t.push_back(internal::to_array(det[c][v].cam_T_board));
      }
    check_rotation_diversity(g, opt.min_rotation_deg, cam.name);
    T[c] = internal::to_iso(hand_eye(g, t));
    for (int v = 0; v < nview; ++v)
      if (det[c][v].ok) board_estimates.push_back(internal::to_iso(cap.views[v].base_T_tcp) * T[c] * det[c][v].cam_T_board);
  }
  if (!in_hand) board_pose = internal::mean_pose(board_estimates);
  for (int c = 0; c < ncam && !in_hand; ++c) {
    if (cap.cameras[c].on_tcp) continue;
    std::vector<Iso> est;
    for (int v = 0; v < nview; ++v)
      if (det[c][v].ok) est.push_back(board_pose * det[c][v].cam_T_board.inverse());
    T[c] = internal::mean_pose(est);
  }
}

// The joint refinement (Ceres) of every camera's pose, the board's pose (and scale) and the
// intrinsics of the cameras that can refine them, over every corner observation; with
// drop_outliers, the views flagged as outliers are left out and it runs once more.
struct Refinement {
  const Capture& cap;
  const SolveOptions& opt;
  const std::vector<Eigen::Vector3d>& P;
  const int ncam, nview;
  const bool in_hand;
  std::vector<Iso> T;  // base_T_cam or tcp_T_cam
  // The board's pose: base_T_board on the table, tcp_T_board in the hand.
  Iso board_pose = Iso::Identity();
  std::vector<Obs> obs;
  std::vector<std::array<double, 4>> q;  // Eigen order x y z w; [ncam] = board
  std::vector<std::array<double, 3>> t;
  double board_scale = 1.0;
  std::vector<internal::Pinhole> pin;
  // fx fy cx cy per camera: a parameter block, constant unless refined.
  std::vector<std::array<double, 4>> kin;
  std::vector<char> refine_k;
  double res_scale = 1.0;
  // Per camera and view: sum of squared residuals and count, over all observations (used or not).
  std::vector<std::vector<double>> view_ss;
  std::vector<std::vector<int>> view_n;
  std::vector<std::vector<char>> dropped;
  std::unique_ptr<ceres::Problem> problem;
  ceres::Solver::Summary summary;
  int total_iterations = 0;
  size_t used_obs = 0;

  Refinement(const Capture& c, const SolveOptions& o, const std::vector<Eigen::Vector3d>& corners, bool hand)
      : cap(c), opt(o), P(corners), ncam(static_cast<int>(c.cameras.size())), nview(static_cast<int>(c.views.size())),
        in_hand(hand), T(ncam, Iso::Identity()) {}
  Refinement(const Refinement&) = delete;  // Ceres holds pointers into the parameter blocks

  void store(int i, const Iso& X) {
    Eigen::Quaterniond qq(X.linear());
    qq.normalize();
    q[i] = {qq.x(), qq.y(), qq.z(), qq.w()};
    t[i] = {X.translation().x(), X.translation().y(), X.translation().z()};
  }
  Iso load(int i) const {
    Iso X = Iso::Identity();
    X.linear() = Eigen::Quaterniond(q[i][3], q[i][0], q[i][1], q[i][2]).normalized().toRotationMatrix();
    X.translation() = Eigen::Vector3d(t[i][0], t[i][1], t[i][2]);
    return X;
  }
  Iso cam_T_board_of(int c, int v) const {
    if (in_hand) return T[c].inverse() * internal::to_iso(cap.views[v].base_T_tcp) * board_pose;
    if (cap.cameras[c].on_tcp) return (internal::to_iso(cap.views[v].base_T_tcp) * T[c]).inverse() * board_pose;
    return T[c].inverse() * board_pose;
  }
  Eigen::Vector3d corner(int id) const { return P[id] * res_scale; }

  // The observations (the detected corners of the views with a pose), the parameter blocks from
  // the initial poses and the intrinsics to refine (refused when no camera can).
  void set_up(const std::vector<std::vector<Det>>& det) {
    for (int c = 0; c < ncam; ++c)
      for (int v = 0; v < nview; ++v) {
        const auto& d = det[c][v];
        if (!d.ok) continue;
        for (int k = 0; k < d.d.size(); ++k) obs.push_back({c, v, d.d.ids[k], Eigen::Vector2d(d.d.corners[k].x, d.d.corners[k].y)});
      }
    q.resize(ncam + 1);
    t.resize(ncam + 1);
    for (int c = 0; c < ncam; ++c) store(c, T[c]);
    store(ncam, board_pose);
    for (const auto& cam : cap.cameras) pin.push_back(pinhole(cam));
    kin.resize(ncam);
    refine_k.assign(ncam, 0);
    for (int c = 0; c < ncam; ++c) {
      kin[c] = {pin[c].fx, pin[c].fy, pin[c].cx, pin[c].cy};
      refine_k[c] = opt.refine_intrinsics && (cap.cameras[c].on_tcp || in_hand);
    }
    if (opt.refine_intrinsics) {
      if (std::count(refine_k.begin(), refine_k.end(), 1) == 0)
        throw dq::Error(opt.capture, "intrinsics refinement needs a camera on the TCP: a fixed camera sees the static board "
                                     "from one pose only, where its focal length and the board's distance cannot be told apart");
      for (int c = 0; c < ncam; ++c)
        if (!refine_k[c]) log::info("intrinsics of fixed camera '{}' kept as given (one board pose)", cap.cameras[c].name);
    }
    dropped.assign(ncam, std::vector<char>(nview, 0));
  }

  void residuals() {
    view_ss.assign(ncam, std::vector<double>(nview, 0));
    view_n.assign(ncam, std::vector<int>(nview, 0));
    for (const auto& o : obs) {
      Eigen::Vector2d e = project_point(pin[o.cam], cam_T_board_of(o.cam, o.view) * corner(o.id)) - o.uv;
      view_ss[o.cam][o.view] += e.squaredNorm();
      view_n[o.cam][o.view] += 1;
    }
  }
  double view_threshold(int c, const std::vector<std::vector<char>>& skip) const {
    std::vector<double> rms;
    for (int v = 0; v < nview; ++v)
      if (view_n[c][v] > 0 && !skip[c][v]) rms.push_back(std::sqrt(view_ss[c][v] / view_n[c][v]));
    return std::max(opt.outlier_px, 3.0 * median(rms));
  }

  // A new problem over the observations not dropped: poses, board and intrinsics as parameter
  // blocks (the board's scale and the intrinsics not refined held constant).
  void build_problem() {
    problem = std::make_unique<ceres::Problem>();
    for (int i = 0; i <= ncam; ++i) {
      problem->AddParameterBlock(q[i].data(), 4, new ceres::EigenQuaternionManifold);
      problem->AddParameterBlock(t[i].data(), 3);
    }
    for (int c = 0; c < ncam; ++c) problem->AddParameterBlock(kin[c].data(), 4);
    used_obs = 0;
    for (const auto& o : obs) {
      if (dropped[o.cam][o.view]) continue;
      auto* f = new internal::ReprojectionCost;
      f->cam = pin[o.cam];
      f->P = P[o.id];
      f->uv = o.uv;
      using Chain = internal::ReprojectionCost::Chain;
      f->chain = in_hand ? Chain::kBoardInHand : cap.cameras[o.cam].on_tcp ? Chain::kTcpCamera : Chain::kFixedCamera;
      if (f->chain != Chain::kFixedCamera) {
        Iso X = internal::to_iso(cap.views[o.view].base_T_tcp);
        f->R_tcp = X.linear();
        f->t_tcp = X.translation();
      }
      problem->AddResidualBlock(new ceres::AutoDiffCostFunction<internal::ReprojectionCost, 2, 4, 3, 4, 3, 1, 4>(f),
                                new ceres::HuberLoss(opt.huber_px), q[o.cam].data(), t[o.cam].data(), q[ncam].data(),
                                t[ncam].data(), &board_scale, kin[o.cam].data());
      ++used_obs;
    }
    if (!opt.refine_board_scale) problem->SetParameterBlockConstant(&board_scale);
    for (int c = 0; c < ncam; ++c)
      if (!refine_k[c]) problem->SetParameterBlockConstant(kin[c].data());
  }

  // Solves the problem and takes its solution (poses, board scale, intrinsics) and residuals.
  void solve_problem() {
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    so.max_num_iterations = 200;
    so.function_tolerance = 1e-12;
    so.gradient_tolerance = 1e-12;
    so.parameter_tolerance = 1e-12;
    so.num_threads = 1;
    log::info("refining {} cameras and the board over {} corner observations (Ceres, SuiteSparse)", ncam, used_obs);
    ceres::Solve(so, problem.get(), &summary);
    if (!summary.IsSolutionUsable()) throw dq::Error(opt.capture, "Ceres refinement failed: " + summary.message);
    total_iterations += static_cast<int>(summary.iterations.size());
    for (int c = 0; c < ncam; ++c) T[c] = load(c);
    board_pose = load(ncam);
    res_scale = board_scale;
    for (int c = 0; c < ncam; ++c) {
      pin[c].fx = kin[c][0];
      pin[c].fy = kin[c][1];
      pin[c].cx = kin[c][2];
      pin[c].cy = kin[c][3];
    }
    residuals();
  }

  // Marks the views whose RMS is over their camera's threshold as dropped (keeping enough views to
  // calibrate each camera); returns how many, and names them in *which.
  int drop_outlier_views(std::string* which) {
    int ndrop = 0;
    for (int c = 0; c < ncam; ++c) {
      const double thr = view_threshold(c, dropped);
      std::vector<int> bad;
      int good = 0;
      for (int v = 0; v < nview; ++v) {
        if (view_n[c][v] == 0) continue;
        if (std::sqrt(view_ss[c][v] / view_n[c][v]) > thr)
          bad.push_back(v);
        else
          ++good;
      }
      // Keep enough views to calibrate the camera; otherwise the RMS check below decides.
      if (bad.empty() || good < (cap.cameras[c].on_tcp || in_hand ? opt.min_views : 1)) continue;
      for (int v : bad) {
        dropped[c][v] = 1;
        *which += fmt::format("{}{} view {}", which->empty() ? "" : ", ", cap.cameras[c].name, cap.views[v].index);
        ++ndrop;
      }
    }
    return ndrop;
  }

  // One joint refinement; with drop_outliers, the views flagged as outliers are left out and the
  // refinement runs once more from its own solution.
  void refine() {
    for (int round = 0; round < 2; ++round) {
      build_problem();
      solve_problem();
      if (!opt.drop_outliers || round == 1) break;
      std::string which;
      const int ndrop = drop_outlier_views(&which);
      if (ndrop == 0) break;
      log::warn("left out {} outlier view(s) ({}) and refined again", ndrop, which);
    }
  }
};

// Camera c's result: its pose (and initialisation), intrinsics, per-view residuals, the standard
// deviations of its pose (from the covariance, when there is one) and its error against the truth.
CameraResult camera_result(const Refinement& R, int c, const Iso& T_init, int seen, const ceres::Covariance* cov,
                           double sigma2, const std::optional<Truth>& truth) {
  const auto& cam = R.cap.cameras[c];
  CameraResult r;
  r.name = cam.name;
  r.serial = cam.serial;
  r.on_tcp = cam.on_tcp;
  r.T = internal::to_array(R.T[c]);
  r.T_init = internal::to_array(T_init);
  r.intrinsics = R.kin[c];
  r.intrinsics_given = {cam.K[0], cam.K[4], cam.K[2], cam.K[5]};
  r.intrinsics_refined = R.refine_k[c];
  if (r.intrinsics_refined)
    log::info("camera '{}': intrinsics refined from fx fy cx cy {:.2f} {:.2f} {:.2f} {:.2f} to {:.2f} {:.2f} {:.2f} {:.2f}",
              cam.name, r.intrinsics_given[0], r.intrinsics_given[1], r.intrinsics_given[2], r.intrinsics_given[3],
              r.intrinsics[0], r.intrinsics[1], r.intrinsics[2], r.intrinsics[3]);
  double ss = 0;
  int n = 0;
  const double thr = R.view_threshold(c, R.dropped);
  for (int v = 0; v < R.nview; ++v) {
    if (R.view_n[c][v] == 0) continue;
    ViewResidual vr;
    vr.view = R.cap.views[v].index;
    vr.corners = R.view_n[c][v];
    vr.rms_px = std::sqrt(R.view_ss[c][v] / R.view_n[c][v]);
    vr.dropped = R.dropped[c][v];
    vr.outlier = vr.dropped || vr.rms_px > thr;
    r.views.push_back(vr);
    if (vr.dropped) continue;
    ss += R.view_ss[c][v];
    n += R.view_n[c][v];
  }
  r.observations = n;
  r.views_seen = seen - static_cast<int>(std::count(R.dropped[c].begin(), R.dropped[c].end(), 1));
  r.rms_px = std::sqrt(ss / std::max(1, n));
  if (cov) {
    double cq[9], ct[9];
    cov->GetCovarianceMatrixInTangentSpace({R.q[c].data()}, cq);  // 3x3: the manifold's tangent
    cov->GetCovarianceBlock(R.t[c].data(), R.t[c].data(), ct);
    for (int i = 0; i < 3; ++i) {
      r.std_mm[i] = 1000.0 * std::sqrt(std::max(0.0, sigma2 * ct[4 * i]));
      // EigenQuaternionManifold: q + d = [cos|d|, sin|d| d/|d|] * q, a rotation by 2|d|.
      r.std_deg[i] = 2.0 * std::sqrt(std::max(0.0, sigma2 * cq[4 * i])) * 180.0 / M_PI;
    }
  }
  if (truth) {
    const auto& m = cam.on_tcp ? truth->tcp_T_cam : truth->base_T_cam;
    auto it = m.find(cam.name);
    if (it != m.end()) {
      auto [emm, edeg] = pose_error(r.T, it->second);
      r.err_mm = emm;
      r.err_deg = edeg;
      auto [imm, ideg] = pose_error(r.T_init, it->second);
      r.init_err_mm = imm;
      r.init_err_deg = ideg;
    }
  }
  return r;
}

// The calibration folder: <out or capture/calibrations>/<timestamp>, -2, -3... when taken.
stdfs::path calibration_dir(const SolveOptions& opt) {
  const stdfs::path root = opt.out.empty() ? stdfs::path(opt.capture) / "calibrations" : stdfs::path(opt.out);
  std::string stamp = opt.timestamp.empty() ? utc_stamp() : opt.timestamp;
  stdfs::path dir = root / stamp;
  for (int k = 2; stdfs::exists(dir); ++k) dir = root / fmt::format("{}-{}", stamp, k);
  fs::make_dirs(dir);
  return dir;
}

// calibration.json (every camera's intrinsics and pose, the board's) and its .sha256; sets res.sha256.
void write_calibration(const stdfs::path& dir, const Capture& cap, const SolveOptions& opt, bool in_hand, SolveResult& res) {
  json cams = json::object();
  for (size_t c = 0; c < cap.cameras.size(); ++c) {
    const auto& cam = cap.cameras[c];
    const auto& r = res.cameras[c];
    std::array<double, 9> K = cam.K;
    K[0] = r.intrinsics[0], K[4] = r.intrinsics[1], K[2] = r.intrinsics[2], K[5] = r.intrinsics[3];
    json e = {{"name", cam.name},          {"model", cam.model},         {"mount", cam.on_tcp ? "tcp" : "fixed"},
              {"width", cam.width},        {"height", cam.height},       {"K", K},
              {"intrinsics_refined", r.intrinsics_refined},
              {"distortion", cam.distortion}, {"depth_scale", cam.depth_scale}, {"rms_px", r.rms_px},
              {"std_mm", r.std_mm},        {"std_deg", r.std_deg}};
    e[cam.on_tcp ? "tcp_T_cam" : "base_T_cam"] = mat4_json(r.T);
    cams[cam.serial] = e;
  }
  const std::string capture_json = (stdfs::path(opt.capture) / "capture.json").string();
  json calib = {{"format", "dq-calibration"},
                {"version", 1},
                {"created_utc", utc_now_iso8601()},
                {"capture", stdfs::absolute(opt.capture).lexically_normal().string()},
                {"capture_sha256", sha256_file(capture_json)},
                {"base_frame", "robot base (x forward, y left, z up); camera optical frame x right, y down, z forward"},
                {"board", to_json(cap.board)},
                {"board_mount", cap.board_mount},
                {in_hand ? "tcp_T_board" : "base_T_board", mat4_json(in_hand ? res.tcp_T_board : res.base_T_board)},
                {"board_scale", res.board_scale},
                {"rms_px", res.rms_px},
                {"cameras", cams}};
  const std::string calib_text = calib.dump(2) + "\n";
  fs::atomic_write(dir / "calibration.json", calib_text);
  res.sha256 = sha256_hex(calib_text);
  fs::atomic_write(dir / "calibration.json.sha256", res.sha256 + "  calibration.json\n");
}

// report.json and report.txt: the fit overall and per camera and view, the merged-cloud check.
void write_report(const stdfs::path& dir, const SolveOptions& opt, const SolveResult& res, int nview, size_t nobs,
                  const ceres::Solver::Summary& summary, double sigma2) {
  json rep_cams = json::array();
  std::string txt = fmt::format("dq calibrate solve {}\n{} views, {} corner observations, {} Ceres iterations ({}), "
                                "overall RMS {:.3f} px\n\n",
                                opt.capture, nview, nobs, res.iterations, summary.termination_type == ceres::CONVERGENCE ? "converged" : "stopped", res.rms_px);
  for (const auto& r : res.cameras) {
    json vj = json::array();
    for (const auto& v : r.views) vj.push_back({{"view", v.view}, {"corners", v.corners}, {"rms_px", v.rms_px}, {"outlier", v.outlier}, {"left_out", v.dropped}});
    json cj = {{"name", r.name},   {"serial", r.serial},          {"mount", r.on_tcp ? "tcp" : "fixed"},
               {"rms_px", r.rms_px}, {"views_seen", r.views_seen}, {"observations", r.observations},
               {"std_mm", r.std_mm}, {"std_deg", r.std_deg},     {"views", vj},
               {r.on_tcp ? "tcp_T_cam" : "base_T_cam", mat4_json(r.T)}};
    txt += fmt::format("{} ({}, {}): {} views, {} corners, RMS {:.3f} px, std [{:.3f} {:.3f} {:.3f}] mm [{:.4f} {:.4f} "
                       "{:.4f}] deg",
                       r.name, r.serial, r.on_tcp ? "on the TCP: tcp_T_cam" : "fixed: base_T_cam", r.views_seen,
                       r.observations, r.rms_px, r.std_mm[0], r.std_mm[1], r.std_mm[2], r.std_deg[0], r.std_deg[1],
                       r.std_deg[2]);
    if (r.intrinsics_refined) {
      cj["intrinsics"] = {{"given", r.intrinsics_given}, {"refined", r.intrinsics}};
      txt += fmt::format("; intrinsics refined: fx fy cx cy {:.2f} {:.2f} {:.2f} {:.2f} (given {:.2f} {:.2f} {:.2f} {:.2f})",
                         r.intrinsics[0], r.intrinsics[1], r.intrinsics[2], r.intrinsics[3], r.intrinsics_given[0],
                         r.intrinsics_given[1], r.intrinsics_given[2], r.intrinsics_given[3]);
    }
    if (r.err_mm) {
      cj["error_vs_truth"] = {{"mm", *r.err_mm}, {"deg", *r.err_deg}, {"init_mm", *r.init_err_mm}, {"init_deg", *r.init_err_deg}};
      txt += fmt::format("; vs truth {:.3f} mm {:.4f} deg (init {:.3f} mm {:.4f} deg)", *r.err_mm, *r.err_deg,
                         *r.init_err_mm, *r.init_err_deg);
    }
    txt += "\n";
    for (const auto& v : r.views)
      txt += fmt::format("  view {:3d}: {:3d} corners, RMS {:.3f} px{}\n", v.view, v.corners, v.rms_px,
                         v.dropped ? "  OUTLIER (left out)" : v.outlier ? "  OUTLIER" : "");
    rep_cams.push_back(cj);
  }
  if (res.icp)
    txt += fmt::format("\nmerged-cloud check, view {}: ICP aligns {}'s cloud ({} points) onto {}'s ({} points) by {:.3f} mm "
                       "and {:.4f} deg; correspondence rms {:.2f} mm{}\n",
                       res.icp->view, res.icp->moving_camera, res.icp->points_moving, res.icp->fixed_camera,
                       res.icp->points_fixed, res.icp->mm, res.icp->deg, res.icp->rms_mm,
                       res.icp->converged ? "" : " (ICP did not converge)");
  json report = {{"capture", opt.capture},           {"calibration_sha256", res.sha256}, {"rms_px", res.rms_px},
                 {"observations", res.observations}, {"iterations", res.iterations},    {"ceres", summary.BriefReport()},
                 {"pixel_sigma_est", std::sqrt(sigma2)}, {"cameras", rep_cams}};
  if (res.icp)
    report["merged_cloud_check"] = {{"view", res.icp->view},       {"fixed", res.icp->fixed_camera},
                                    {"moving", res.icp->moving_camera}, {"mm", res.icp->mm},
                                    {"deg", res.icp->deg},         {"rms_mm", res.icp->rms_mm},
                                    {"converged", res.icp->converged}};
  fs::atomic_write(dir / "report.json", report.dump(2) + "\n");
  fs::atomic_write(dir / "report.txt", txt);
}

// Detected vs reprojected corners, one PNG per camera (its view with the most corners).
void write_reprojection_images(const stdfs::path& dir, const Detections& D, const Refinement& R, const SolveResult& res) {
  for (int c = 0; c < R.ncam; ++c) {
    int v = D.best_view[c];
    if (v < 0 || D.best_image[c].empty()) continue;
    cv::Mat img = D.best_image[c].clone();
    const auto& d = D.det[c][v].d;
    Iso X = R.cam_T_board_of(c, v);
    for (int k = 0; k < d.size(); ++k) {
      Eigen::Vector2d pr = project_point(R.pin[c], X * R.corner(d.ids[k]));
      cv::Point2f det_pt = d.corners[k], rep(static_cast<float>(pr.x()), static_cast<float>(pr.y()));
      cv::circle(img, det_pt, 4, cv::Scalar(0, 200, 0), 1, cv::LINE_AA);                              // detected
      cv::drawMarker(img, rep, cv::Scalar(0, 0, 255), cv::MARKER_CROSS, 7, 1, cv::LINE_AA);            // reprojected
      cv::line(img, det_pt, det_pt + 20.0f * (rep - det_pt), cv::Scalar(255, 0, 255), 1, cv::LINE_AA); // error x20
    }
    cv::putText(img, fmt::format("{} view {}: green detected, red reprojected, magenta error x20; RMS {:.3f} px",
                                 R.cap.cameras[c].name, R.cap.views[v].index, res.cameras[c].rms_px),
                cv::Point(8, 16), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 255), 1, cv::LINE_AA);
    const std::string path = (dir / (R.cap.cameras[c].name + ".reprojection.png")).string();
    if (!cv::imwrite(path, img)) throw dq::Error(path, "cannot write the image");
  }
}

}  // namespace

SolveResult solve(const SolveOptions& opt) {
  const Capture cap = load_capture(opt.capture);
  const auto truth = load_truth(opt.capture);
  const int ncam = static_cast<int>(cap.cameras.size()), nview = static_cast<int>(cap.views.size());
  const auto P = board_corners(cap.board);

  // ---- detection and per-view PnP --------------------------------------------------------------
  const Detections D = detect_boards(cap, opt, P);

  // ---- which cameras can be calibrated ---------------------------------------------------------
  const bool in_hand = cap.board_mount == "hand";  // load_capture refuses TCP cameras then
  const std::vector<int> seen = check_cameras(cap, opt, D, in_hand);

  // ---- initialisation --------------------------------------------------------------------------
  Refinement R(cap, opt, P, in_hand);
  initial_poses(cap, opt, D.det, in_hand, R.T, R.board_pose);
  const std::vector<Iso> T_init = R.T;

  // ---- joint refinement ------------------------------------------------------------------------
  R.set_up(D.det);
  R.refine();

  // ---- residuals -------------------------------------------------------------------------------
  SolveResult res;
  res.observations = static_cast<int>(R.used_obs);
  res.iterations = R.total_iterations;
  res.board_mount = cap.board_mount;
  (in_hand ? res.tcp_T_board : res.base_T_board) = internal::to_array(R.board_pose);
  res.board_scale = R.res_scale;
  if (opt.refine_board_scale) log::info("board scale refined to {:.5f} (squares {:.3f} mm)", R.res_scale, 1000 * R.res_scale * cap.board.square_m);
  double total_ss = 0;
  for (int c = 0; c < ncam; ++c)
    for (int v = 0; v < nview; ++v)
      if (!R.dropped[c][v]) total_ss += R.view_ss[c][v];
  res.rms_px = std::sqrt(total_ss / std::max<size_t>(1, R.used_obs));

  // ---- covariance ------------------------------------------------------------------------------
  // Ceres' covariance assumes unit-variance residuals; scale by the estimated pixel variance.
  const int nparams = 6 * (ncam + 1) + 4 * static_cast<int>(std::count(R.refine_k.begin(), R.refine_k.end(), 1));
  const double dof = std::max(1.0, 2.0 * R.used_obs - nparams);
  const double sigma2 = total_ss / dof;
  ceres::Covariance::Options copt;
  copt.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  copt.algorithm_type = ceres::SPARSE_QR;
  ceres::Covariance cov(copt);
  std::vector<std::pair<const double*, const double*>> blocks;
  for (int c = 0; c < ncam; ++c) {
    blocks.emplace_back(R.q[c].data(), R.q[c].data());
    blocks.emplace_back(R.t[c].data(), R.t[c].data());
  }
  const bool have_cov = cov.Compute(blocks, R.problem.get());
  if (!have_cov) log::warn("the covariance of the extrinsics could not be computed (rank-deficient problem)");

  for (int c = 0; c < ncam; ++c)
    res.cameras.push_back(camera_result(R, c, T_init[c], seen[c], have_cov ? &cov : nullptr, sigma2, truth));
  {
    const CameraResult* worst = &res.cameras[0];
    for (const auto& r : res.cameras)
      if (r.rms_px > worst->rms_px) worst = &r;
    if (worst->rms_px > opt.max_rms_px)
      throw dq::Error(opt.capture, fmt::format("the fit is poor: camera '{}' reprojects with {:.2f} px RMS (limit {:.2f} "
                                               "px); check the intrinsics, the board size and the TCP poses",
                                               worst->name, worst->rms_px, opt.max_rms_px));
  }

  // ---- merged-cloud check: the two fixed cameras' depth of view 0 in the base frame, ICP --------
  {
    std::map<std::string, Mat4> fixed;
    for (const auto& r : res.cameras)
      if (!r.on_tcp) fixed[r.name] = r.T;
    if (fixed.size() >= 2) {
      res.icp = merged_cloud_check(cap, fixed, 0);
      log::info("merged-cloud check (view {}): ICP moves {}'s cloud onto {}'s by {:.2f} mm, {:.3f} deg (rms {:.2f} mm)",
                res.icp->view, res.icp->moving_camera, res.icp->fixed_camera, res.icp->mm, res.icp->deg, res.icp->rms_mm);
    }
  }

  // ---- the calibration folder ------------------------------------------------------------------
  const stdfs::path dir = calibration_dir(opt);
  res.dir = dir.string();
  write_calibration(dir, cap, opt, in_hand, res);
  write_report(dir, opt, res, nview, R.obs.size(), R.summary, sigma2);

  // ---- detected vs reprojected corners, one PNG per camera (its view with the most corners) ------
  if (opt.images) write_reprojection_images(dir, D, R, res);
  return res;
}

}  // namespace dq::calib
