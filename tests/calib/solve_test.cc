// End to end in simulation: rendered ChArUco views -> dq::calib::solve -> extrinsics vs the truth;
// and the bad-input errors (too few views, board never seen, pure translation).
#include <gtest/gtest.h>

#include <array>
#include <filesystem>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "calib/capture.h"
#include "calib/solve.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "tests/testing/testing.h"

namespace dq::calib {
namespace {

namespace stdfs = std::filesystem;

SimCaptureOptions sim_opts(const stdfs::path& out, int views, uint64_t seed) {
  SimCaptureOptions o;
  o.out = out.string();
  o.views = views;
  o.seed = seed;
  return o;
}

std::string solve_error(const SimCaptureOptions& co) {
  capture_sim(co);
  SolveOptions so;
  so.capture = co.out;
  so.images = false;
  try {
    solve(so);
  } catch (const dq::Error& e) {
    return e.what();
  }
  return "";
}

void print(const SolveResult& r, const char* label) {
  std::printf("[%s] overall RMS %.3f px, %d corners\n", label, r.rms_px, r.observations);
  for (const auto& c : r.cameras)
    std::printf("[%s]   %-13s RMS %.3f px, %2d views, error %.3f mm %.4f deg (init %.3f mm %.4f deg), std %.3f %.3f %.3f mm "
                "%.4f %.4f %.4f deg\n",
                label, c.name.c_str(), c.rms_px, c.views_seen, c.err_mm.value_or(-1), c.err_deg.value_or(-1),
                c.init_err_mm.value_or(-1), c.init_err_deg.value_or(-1), c.std_mm[0], c.std_mm[1], c.std_mm[2],
                c.std_deg[0], c.std_deg[1], c.std_deg[2]);
}

// Writes camera `name`'s intrinsics in the capture 3% off in focal length and +4 / -3 px off in the
// principal point (a wrong factory calibration); returns the true K.
std::array<double, 9> spoil_intrinsics(const std::string& capture, const std::string& name) {
  const auto path = stdfs::path(capture) / "capture.json";
  auto j = nlohmann::json::parse(fs::read_file(path));
  std::array<double, 9> truth{};
  for (auto& cam : j["cameras"])
    if (cam["name"] == name) {
      truth = cam["K"].get<std::array<double, 9>>();
      cam["K"][0] = truth[0] * 1.03;
      cam["K"][4] = truth[4] * 1.03;
      cam["K"][2] = truth[2] + 4.0;
      cam["K"][5] = truth[5] - 3.0;
    }
  EXPECT_GT(truth[0], 0) << "no camera " << name;
  fs::atomic_write(path, j.dump(2));
  return truth;
}

// The capture solved with the intrinsics held as given, then refined.
std::pair<SolveResult, SolveResult> solve_held_and_refined(const std::string& capture, const std::string& label) {
  SolveOptions so;
  so.capture = capture;
  so.images = false;
  so.max_rms_px = 100;  // the unrefined fit is poor on purpose
  SolveResult held = solve(so);
  print(held, (label + ", held").c_str());
  so.refine_intrinsics = true;
  SolveResult refined = solve(so);
  print(refined, (label + ", refined").c_str());
  return {held, refined};
}

void expect_intrinsics_near(const CameraResult& c, const std::array<double, 9>& truth, double px) {
  ASSERT_TRUE(c.intrinsics_refined) << c.name;
  std::printf("[refined] %s fx fy cx cy %.3f %.3f %.3f %.3f (truth %.3f %.3f %.3f %.3f)\n", c.name.c_str(),
              c.intrinsics[0], c.intrinsics[1], c.intrinsics[2], c.intrinsics[3], truth[0], truth[4], truth[2], truth[5]);
  EXPECT_NEAR(c.intrinsics[0], truth[0], 0.003 * truth[0]) << c.name;
  EXPECT_NEAR(c.intrinsics[1], truth[4], 0.003 * truth[4]) << c.name;
  EXPECT_NEAR(c.intrinsics[2], truth[2], px) << c.name;
  EXPECT_NEAR(c.intrinsics[3], truth[5], px) << c.name;
}

TEST(CalibSolve, NoiseFreeRendersMeetTheTruthWithin2mmAnd0p2deg) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 15, 1);
  capture_sim(co);
  SolveOptions so;
  so.capture = co.out;
  SolveResult r = solve(so);
  print(r, "noise-free");
  ASSERT_EQ(r.cameras.size(), 3u);
  for (const auto& c : r.cameras) {
    ASSERT_TRUE(c.err_mm.has_value()) << c.name;
    EXPECT_LT(*c.err_mm, 2.0) << c.name;
    EXPECT_LT(*c.err_deg, 0.2) << c.name;
    EXPECT_LT(c.rms_px, 0.5) << c.name;
    EXPECT_GT(c.std_mm[0], 0) << c.name;
  }
  // The calibration folder: JSON with every camera by serial, and its hash.
  const std::string text = fs::read_file(stdfs::path(r.dir) / "calibration.json");
  EXPECT_EQ(sha256_hex(text), r.sha256);
  EXPECT_EQ(fs::read_file(stdfs::path(r.dir) / "calibration.json.sha256").substr(0, 64), r.sha256);
  auto j = nlohmann::json::parse(text);
  EXPECT_EQ(j["format"], "dq-calibration");
  EXPECT_EQ(j["cameras"]["sim-0"]["base_T_cam"].size(), 16u);
  EXPECT_EQ(j["cameras"]["sim-2"]["mount"], "tcp");
  EXPECT_EQ(j["cameras"]["sim-2"]["tcp_T_cam"].size(), 16u);
  for (const char* cam : {"global_left", "global_right", "wrist"})
    EXPECT_TRUE(stdfs::exists(stdfs::path(r.dir) / (std::string(cam) + ".reprojection.png"))) << cam;
  EXPECT_TRUE(stdfs::exists(stdfs::path(r.dir) / "report.txt"));
}

TEST(CalibSolve, PixelNoiseIsReportedAndBounded) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 12, 7);
  co.noise_px = 0.5;
  co.noise_depth_m = 0.002;
  capture_sim(co);
  SolveOptions so;
  so.capture = co.out;
  so.images = false;
  SolveResult r = solve(so);
  print(r, "noise 0.5 px");
  for (const auto& c : r.cameras) {
    EXPECT_LT(*c.err_mm, 10.0) << c.name;
    EXPECT_LT(*c.err_deg, 1.0) << c.name;
    EXPECT_GT(c.rms_px, 0.1) << c.name;  // the noise shows in the residuals
  }
}

TEST(CalibSolve, AViewWithAWrongTcpPoseIsFlaggedAsAnOutlier) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 12, 5);
  capture_sim(co);
  // Corrupt view 4's recorded TCP pose by 15 mm (as a robot reporting a stale pose would).
  const auto path = tmp / "cap" / "capture.json";
  auto j = nlohmann::json::parse(fs::read_file(path));
  j["views"][4]["tcp"][0] = j["views"][4]["tcp"][0].get<double>() + 0.015;
  j["views"][4]["base_T_tcp"][3] = j["views"][4]["base_T_tcp"][3].get<double>() + 0.015;
  fs::atomic_write(path, j.dump(2));
  SolveOptions so;
  so.capture = co.out;
  so.images = false;
  SolveResult r = solve(so);
  print(r, "one bad TCP pose");
  const CameraResult& wrist = r.cameras[2];
  ASSERT_EQ(wrist.name, "wrist");
  int flagged = 0;
  for (const auto& v : wrist.views) {
    if (v.view == 4) {
      EXPECT_TRUE(v.outlier) << "view 4 RMS " << v.rms_px;
      EXPECT_TRUE(v.dropped) << "view 4 RMS " << v.rms_px;
    }
    flagged += v.outlier;
  }
  EXPECT_LE(flagged, 2);
  // Left out, the bad view does not spoil the result: the noise-free bound still holds.
  for (const auto& c : r.cameras) {
    EXPECT_LT(*c.err_mm, 2.0) << c.name;
    EXPECT_LT(*c.err_deg, 0.2) << c.name;
  }
  // Kept in (--keep-outliers), the fit is refused rather than returned: the bad pose is 15 mm off.
  so.drop_outliers = false;
  try {
    solve(so);
    FAIL() << "a fit with a 15 mm TCP error was accepted";
  } catch (const dq::Error& e) {
    EXPECT_NE(std::string(e.what()).find("the fit is poor: camera 'wrist'"), std::string::npos) << e.what();
  }
}

// Intrinsics refinement: the capture's wrist intrinsics written 3% off in focal length and a few
// pixels off in the principal point (a wrong factory calibration). Held as given, the fit is
// poorer; refined, fx fy cx cy return close to the renderer's and the extrinsics meet the noise-free
// bound again. The fixed cameras' intrinsics are kept (one board pose each).
TEST(CalibSolve, RefiningIntrinsicsRecoversAWrongWristCalibration) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 15, 1);
  capture_sim(co);
  const auto truth = spoil_intrinsics(co.out, "wrist");
  const auto [held, r] = solve_held_and_refined(co.out, "wrong wrist K");
  const CameraResult& wrist = r.cameras[2];
  ASSERT_EQ(wrist.name, "wrist");
  expect_intrinsics_near(wrist, truth, 1.0);
  EXPECT_LT(wrist.rms_px, held.cameras[2].rms_px);
  for (const auto& c : r.cameras) {
    EXPECT_LT(*c.err_mm, 2.0) << c.name;
    EXPECT_LT(*c.err_deg, 0.2) << c.name;
    if (!c.on_tcp) {
      EXPECT_FALSE(c.intrinsics_refined) << c.name;
    }
  }
  EXPECT_GT(*held.cameras[2].err_mm, *wrist.err_mm);
  // The calibration folder carries the refined K.
  auto cal = nlohmann::json::parse(fs::read_file(stdfs::path(r.dir) / "calibration.json"));
  EXPECT_NEAR(cal["cameras"][wrist.serial]["K"][0].get<double>(), wrist.intrinsics[0], 1e-9);
  EXPECT_TRUE(cal["cameras"][wrist.serial]["intrinsics_refined"].get<bool>());
}

// The board held in the hand (eye-to-hand): the arm shows a 5x4 board to the two fixed cameras from
// 15 poses; they are calibrated against the robot directly, with no wrist camera.
TEST(CalibSolve, BoardInTheHandCalibratesTheFixedCamerasWithin2mmAnd0p2deg) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 15, 1);
  co.board_mount = "hand";
  capture_sim(co);
  const Capture cap = load_capture(co.out);
  EXPECT_EQ(cap.board_mount, "hand");
  ASSERT_EQ(cap.cameras.size(), 2u);  // the wrist camera moves with the board: not captured
  SolveOptions so;
  so.capture = co.out;
  so.images = false;
  SolveResult r = solve(so);
  print(r, "board in the hand");
  ASSERT_EQ(r.cameras.size(), 2u);
  for (const auto& c : r.cameras) {
    ASSERT_TRUE(c.err_mm.has_value()) << c.name;
    EXPECT_FALSE(c.on_tcp);
    EXPECT_LT(*c.err_mm, 2.0) << c.name;
    EXPECT_LT(*c.err_deg, 0.2) << c.name;
    EXPECT_LT(c.rms_px, 0.5) << c.name;
    EXPECT_EQ(c.views_seen, 15) << c.name;
  }
  EXPECT_EQ(r.board_mount, "hand");
  auto j = nlohmann::json::parse(fs::read_file(stdfs::path(r.dir) / "calibration.json"));
  EXPECT_EQ(j["board_mount"], "hand");
  EXPECT_EQ(j["tcp_T_board"].size(), 16u);
  EXPECT_FALSE(j.contains("base_T_board"));
  // The board's TCP pose: the plane's (truth.json) up to the ChArUco frame's in-plane offset, so
  // the normals agree and the board's centre lies on the true plane.
  auto truth = load_truth(co.out);
  ASSERT_TRUE(truth.has_value());
  const Eigen::Matrix4d est = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(r.tcp_T_board.data());
  const Eigen::Matrix4d tru = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(truth->tcp_T_board.data());
  const Eigen::Vector3d n_est = est.block<3, 1>(0, 2), n_tru = tru.block<3, 1>(0, 2);
  EXPECT_GT(std::abs(n_est.dot(n_tru)), std::cos(0.2 * M_PI / 180));
  const Eigen::Vector3d centre = est.block<3, 1>(0, 3) + est.block<3, 3>(0, 0) * Eigen::Vector3d(0.1, 0.08, 0);
  EXPECT_LT(std::abs((centre - tru.block<3, 1>(0, 3)).dot(n_tru)), 0.002);
}

// With the board moving in front of them, the fixed cameras' intrinsics can be refined: global_left's
// written 3% off in focal length and a few pixels off in the principal point.
TEST(CalibSolve, BoardInTheHandRefinesTheFixedCamerasIntrinsics) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 15, 3);
  co.board_mount = "hand";
  capture_sim(co);
  const auto truth = spoil_intrinsics(co.out, "global_left");
  const auto [held, r] = solve_held_and_refined(co.out, "hand, wrong left K");
  const CameraResult& left = r.cameras[0];
  ASSERT_EQ(left.name, "global_left");
  expect_intrinsics_near(left, truth, 1.5);
  EXPECT_GT(*held.cameras[0].err_mm, 5.0);
  for (const auto& c : r.cameras) {
    EXPECT_TRUE(c.intrinsics_refined) << c.name;
    EXPECT_LT(*c.err_mm, 2.0) << c.name;
    EXPECT_LT(*c.err_deg, 0.2) << c.name;
  }
}

TEST(CalibSolve, BoardInTheHandWithoutRotationIsDegenerate) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 6, 2);
  co.board_mount = "hand";
  co.motion = Motion::kTranslation;
  std::string e = solve_error(co);
  EXPECT_NE(e.find("degenerate motion"), std::string::npos) << e;
  EXPECT_NE(e.find("global_left"), std::string::npos) << e;
}

TEST(CalibCapture, ACameraOnTheTcpWithTheBoardInTheHandIsRefused) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 1, 2);
  co.board_mount = "hand";
  co.width = 320;
  co.height = 240;
  capture_sim(co);
  const auto path = tmp / "cap" / "capture.json";
  auto j = nlohmann::json::parse(fs::read_file(path));
  j["cameras"][1]["mount"] = "tcp";
  fs::atomic_write(path, j.dump(2));
  try {
    load_capture(co.out);
    FAIL() << "accepted";
  } catch (const dq::Error& e) {
    EXPECT_NE(std::string(e.what()).find("global_right"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("held in the hand"), std::string::npos) << e.what();
  }
}

TEST(CalibSolve, TooFewViewsIsAnErrorNamingTheCount) {
  testing::TempDir tmp("calib");
  std::string e = solve_error(sim_opts(tmp / "cap", 3, 2));
  EXPECT_NE(e.find("too few views"), std::string::npos) << e;
  EXPECT_NE(e.find("seen in 3 of 3 views"), std::string::npos) << e;
}

TEST(CalibSolve, BoardNeverSeenIsAnErrorNamingTheCamera) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 5, 2);
  co.board = false;
  std::string e = solve_error(co);
  EXPECT_NE(e.find("was not seen in any of the 5 views"), std::string::npos) << e;
  EXPECT_NE(e.find("global_left"), std::string::npos) << e;
}

TEST(CalibSolve, PureTranslationIsDegenerate) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 6, 2);
  co.motion = Motion::kTranslation;
  std::string e = solve_error(co);
  EXPECT_NE(e.find("degenerate motion"), std::string::npos) << e;
  EXPECT_NE(e.find("wrist"), std::string::npos) << e;
}

TEST(CalibCapture, FolderFormatRoundTrips) {
  testing::TempDir tmp("calib");
  auto co = sim_opts(tmp / "cap", 2, 9);
  co.width = 320;
  co.height = 240;
  capture_sim(co);
  Capture c = load_capture(co.out);
  EXPECT_EQ(c.backend, "sim");
  ASSERT_EQ(c.views.size(), 2u);
  ASSERT_EQ(c.cameras.size(), 3u);
  EXPECT_TRUE(c.cameras[2].on_tcp);
  EXPECT_EQ(c.cameras[0].width, 320);
  for (const auto& cam : c.cameras) {
    EXPECT_TRUE(stdfs::exists(c.color_path(1, cam.name))) << cam.name;
    EXPECT_TRUE(stdfs::exists(c.depth_path(1, cam.name))) << cam.name;
  }
  auto t = load_truth(co.out);
  ASSERT_TRUE(t.has_value());
  EXPECT_EQ(t->base_T_cam.size(), 2u);
  EXPECT_EQ(t->tcp_T_cam.size(), 1u);
  // A second capture into the same folder needs --force.
  EXPECT_THROW(capture_sim(co), dq::Error);
  co.force = true;
  EXPECT_NO_THROW(capture_sim(co));
}

}  // namespace
}  // namespace dq::calib
