// Import of the public RISE layout, on a fixture written by numpy/PIL (make_rise_fixture.py)
// whose expected values re-do RISE's own indexing (realworld.py), with pickled extrinsics of
// several pickle protocols, and refusal of a malicious pickle and of inconsistent input.
#include "data_formats/import_rise.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "calib/check.h"
#include "core/error.h"
#include "core/fs.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "data_formats/pickle.h"
#include "data_formats/validate.h"
#include "tests/testing/testing.h"

namespace dq::episode {
namespace {

namespace stdfs = std::filesystem;
using nlohmann::json;

stdfs::path make_fixture(const dq::testing::TempDir& tmp, int protocol) {
  stdfs::path root = tmp / ("rise_p" + std::to_string(protocol));
  std::string cmd = std::string(DQ_PYTHON) + " " + dq::testing::source_path("tests/data_formats/make_rise_fixture.py").string() +
                    " " + root.string() + " " + std::to_string(protocol);
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  return root;
}

RiseImportOptions options() {
  RiseImportOptions opt;
  opt.task = "collect_toy";
  opt.intrinsics["104122061850"] = {410, 411, 32, 24};  // the others' come from intrinsics.npy
  return opt;
}

bool has_warning(const RiseImportReport& r, const std::string& needle) {
  return std::any_of(r.warnings.begin(), r.warnings.end(), [&](const std::string& w) { return w.find(needle) != std::string::npos; });
}

// One imported episode against RISE's view of its demo: the reference camera's frames, and for
// each observation the chunk of actions RISE trains on, rebuilt from dq's per-frame actions the
// way dq's trainer reads them (frame min(i + h, n - 1)).
void expect_demo(const Episode& ep, const json& want, const json& cameras, const std::string& ref) {
  const int64_t n = ep.num_frames();
  ASSERT_EQ(n, want["frames"].get<int64_t>());
  EXPECT_EQ(ep.meta().cameras[0].serial, ref);
  EXPECT_EQ(ep.meta().extra["reference_camera"], ref);
  for (const auto& ci : ep.meta().cameras) {
    auto want_T = cameras[ci.serial]["base_T_cam"].get<std::vector<double>>();
    for (int k = 0; k < 16; ++k) EXPECT_NEAR(ci.base_T_cam[k], want_T[k], 1e-9) << ci.serial << " " << k;
    EXPECT_DOUBLE_EQ(ci.depth_scale, cameras[ci.serial]["depth_scale"].get<double>()) << ci.serial;
  }
  auto grip = npy::to_doubles(npy::parse(read_derived(ep, "action_gripper"), "g"), "g");
  ASSERT_EQ(static_cast<int64_t>(grip.size()), n);
  const auto& obs = want["observations"];
  ASSERT_EQ(static_cast<int64_t>(obs.size()), n - 1);  // RISE never observes the last frame
  for (int64_t i = 0; i + 1 < n; ++i) {
    auto tcp = obs[i]["tcp"].get<std::vector<double>>();
    for (int k = 0; k < 7; ++k) EXPECT_DOUBLE_EQ(ep.frame(i).tcp[k], tcp[k]) << "frame " << i;
    const auto& at = obs[i]["action_tcp"];
    const auto& ag = obs[i]["action_gripper"];
    for (size_t h = 0; h < at.size(); ++h) {
      int64_t k = std::min<int64_t>(i + static_cast<int64_t>(h), n - 1);
      auto a = at[h].get<std::vector<double>>();
      for (int c = 0; c < 7; ++c) EXPECT_DOUBLE_EQ(ep.frame(k).action_tcp[c], a[c]) << "obs " << i << " step " << h;
      EXPECT_NEAR(grip[k], ag[h].get<double>(), 1e-15) << "obs " << i << " step " << h;
    }
  }
}

class ImportRise : public ::testing::TestWithParam<int> {};

TEST_P(ImportRise, ImportsEveryDemoOnceAsRiseReadsIt) {
  dq::testing::TempDir tmp;
  stdfs::path root = make_fixture(tmp, GetParam());
  auto expected = json::parse(fs::read_file(root / "expected.json"));
  auto opt = options();
  opt.split = "every";
  auto rep = import_rise(root, tmp / "out", opt);
  EXPECT_EQ(rep.episodes, 3);  // train 2 + val 1; all/ repeats them
  EXPECT_EQ(rep.unmatched_images, 0);
  EXPECT_TRUE(has_warning(rep, "no extrinsics for camera '999999999999'")) << "uncalibrated camera not reported";
  EXPECT_TRUE(has_warning(rep, "disagree; using intrinsics.npy")) << "intrinsics disagreement not reported";

  auto ds = Dataset::open(tmp / "out");
  ASSERT_EQ(ds.episodes().size(), 3u);
  for (size_t e = 0; e < 3; ++e) {
    EXPECT_TRUE(validate(ds.episode_dir(e)).clean());
    Episode ep = ds.episode(e);
    std::string demo = stdfs::path(ep.meta().extra["rise_demo"].get<std::string>()).filename().string();
    SCOPED_TRACE(demo);
    EXPECT_EQ(ep.meta().task, "collect_toy");
    EXPECT_EQ(ep.meta().source, "import-rise");
    EXPECT_EQ(ep.meta().hand, "gripper");
    ASSERT_EQ(ep.meta().cameras.size(), 3u);  // neither the in-hand nor the uncalibrated camera
    expect_demo(ep, expected["demos"][demo], expected["cameras"], kRiseObservationCamera);
    EXPECT_DOUBLE_EQ(ep.meta().cameras[0].K[0], 400.0);  // 750612070851 from intrinsics.npy
    EXPECT_EQ(ep.meta().extra["rise_part"], expected["demos"][demo]["part"]);
  }
  // RISE's calibration, converted into a dq calibration folder that the episodes cite and that
  // lib/calib reads (its hash checked) with the same extrinsics.
  {
    Episode ep = ds.episode(0);
    const auto& cite = ep.meta().extra["calibration"];
    const stdfs::path cdir = tmp / "out" / cite["dir"].get<std::string>();
    const calib::Calibration cal = calib::load_calibration(cdir.string());
    EXPECT_EQ(cal.sha256, cite["sha256"].get<std::string>());
    ASSERT_EQ(cal.cameras.size(), 3u);
    for (const auto& ci : ep.meta().cameras) {
      const calib::CalibratedCamera* cc = nullptr;
      for (const auto& c : cal.cameras)
        if (c.serial == ci.serial) cc = &c;
      ASSERT_NE(cc, nullptr) << ci.serial;
      EXPECT_EQ(cc->mount, "fixed");
      for (int k = 0; k < 16; ++k) EXPECT_DOUBLE_EQ(cc->T[k], ci.base_T_cam[k]) << ci.serial;
      for (int k = 0; k < 9; ++k) EXPECT_DOUBLE_EQ(cc->K[k], ci.K[k]) << ci.serial;
    }
    // The marker's pose is one pose whichever camera's chain gives it: base_T_cam · cam_T_marker.
    for (const auto& [serial, want] : expected["marker_in_base"].items())
      for (int k = 0; k < 16; ++k) EXPECT_NEAR(cal.base_T_board[k], want[k].get<double>(), 1e-9) << serial;
  }
  // RISE's split as a dq split.
  EXPECT_EQ(ds.split("rise", "train"), (std::vector<std::string>{"ep_000000", "ep_000001"}));
  EXPECT_EQ(ds.split("rise", "val"), (std::vector<std::string>{"ep_000002"}));

  const auto& px = expected["pixel"];
  Episode ep = ds.episode(0);
  auto img = ep.images(px["frame"].get<int64_t>(), 0);
  auto bgr = img.color.at<cv::Vec3b>(3, 5);
  auto rgb = px["rgb_at_5_3"].get<std::vector<int>>();
  EXPECT_EQ((std::vector<int>{bgr[2], bgr[1], bgr[0]}), rgb);
  EXPECT_EQ(img.depth.at<uint16_t>(3, 5), px["depth_at_5_3"].get<int>());
  EXPECT_TRUE(stdfs::exists(tmp / "out" / "provenance.json"));
}

INSTANTIATE_TEST_SUITE_P(PickleProtocols, ImportRise, ::testing::Values(2, 3, 4, 5));

TEST(ImportRiseOptions, DefaultSplitIsTrainAndCamerasCanBeChosen) {
  dq::testing::TempDir tmp;
  stdfs::path root = make_fixture(tmp, 4);
  auto expected = json::parse(fs::read_file(root / "expected.json"));
  auto rep = import_rise(root, tmp / "train", options());
  EXPECT_EQ(rep.episodes, 2);
  EXPECT_TRUE(rep.split_file.empty());
  EXPECT_EQ(import_rise(root, tmp / "val", [] { auto o = options(); o.split = "val"; return o; }()).episodes, 1);
  EXPECT_EQ(import_rise(root, tmp / "all", [] { auto o = options(); o.split = "all"; return o; }()).episodes, 3);

  // --camera: only these, the first the reference (its own streams: visible in the TCP values).
  auto opt = options();
  opt.cameras = {"104122061850", "750612070851"};
  import_rise(root, tmp / "cams", opt);
  Episode ep = Dataset::open(tmp / "cams").episode(0);
  ASSERT_EQ(ep.meta().cameras.size(), 2u);
  EXPECT_EQ(ep.meta().cameras[0].serial, "104122061850");
  EXPECT_NE(ep.frame(0).tcp[0], expected["demos"]["scene_0000"]["observations"][0]["tcp"][0].get<double>());

  // --skip-camera, and the missing observation camera reported.
  opt = options();
  opt.skip_cameras = {"750612070851", "999999999999"};
  auto r2 = import_rise(root, tmp / "skip", opt);
  EXPECT_TRUE(has_warning(r2, "observation camera 750612070851 is not in"));
  EXPECT_FALSE(has_warning(r2, "999999999999"));
  EXPECT_EQ(Dataset::open(tmp / "skip").episode(0).meta().cameras.size(), 2u);

  // A requested camera that cannot be imported is an error, not a warning.
  opt = options();
  opt.cameras = {"999999999999"};
  EXPECT_THROW(import_rise(root, tmp / "uncal", opt), Error);
  opt.cameras = {"123"};
  EXPECT_THROW(import_rise(root, tmp / "nocam", opt), Error);
}

TEST(ImportRiseOptions, InhandCamTcpChangesTheExtrinsics) {
  dq::testing::TempDir tmp;
  stdfs::path root = make_fixture(tmp, 4);
  auto expected = json::parse(fs::read_file(root / "expected.json"));
  auto opt = options();
  opt.inhand_cam_tcp[3] = 0.01;  // 1 cm along x
  import_rise(root, tmp / "out", opt);
  const auto& ci = Dataset::open(tmp / "out").episode(0).meta().cameras[0];
  auto want = expected["cameras"][ci.serial]["base_T_cam"].get<std::vector<double>>();
  double d = std::abs(ci.base_T_cam[3] - want[3]) + std::abs(ci.base_T_cam[7] - want[7]) + std::abs(ci.base_T_cam[11] - want[11]);
  EXPECT_GT(d, 0.005);
  opt.inhand_cam_tcp[0] = 2;  // not a rotation
  EXPECT_THROW(import_rise(root, tmp / "bad", opt), Error);
}

TEST(ImportRiseErrors, MaliciousPickleIsRefusedNotRun) {
  dq::testing::TempDir tmp;
  stdfs::path root = make_fixture(tmp, 3);
  stdfs::remove("/tmp/dq-evil-pickle-ran");
  try {
    import_rise(root.string() + "_evil", tmp / "out2", {});
    FAIL() << "malicious pickle accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("posix.system"), std::string::npos) << e.what();
    EXPECT_NE(e.where().find("extrinsics.npy"), std::string::npos) << e.where();
  }
  EXPECT_FALSE(stdfs::exists("/tmp/dq-evil-pickle-ran"));
}

std::string error_of(const stdfs::path& root, const stdfs::path& out, const RiseImportOptions& opt) {
  try {
    import_rise(root, out, opt);
  } catch (const Error& e) {
    return e.where() + ": " + e.what();
  }
  return "";
}

TEST(ImportRiseErrors, InconsistentInputIsNamed) {
  dq::testing::TempDir tmp;
  stdfs::path root = make_fixture(tmp, 3);
  // No intrinsics anywhere for 104122061850.
  EXPECT_NE(error_of(root, tmp / "o1", {}).find("intrinsics of camera 104122061850"), std::string::npos);
  EXPECT_THROW(import_rise(tmp / "nothing", tmp / "o2", {}), Error);
  // RISE's built-in intrinsics are for 1280x720 images: refused for these 64x48 ones.
  stdfs::remove(root / "calib" / "1700000000000" / "intrinsics.npy");
  auto opt = options();
  opt.intrinsics["f0220485"] = {380, 381, 32.5, 22.5};
  EXPECT_NE(error_of(root, tmp / "o3", opt).find("do not fit its 64x48 images"), std::string::npos);
  opt.intrinsics["750612070851"] = {400, 401, 31.5, 23.5};
  EXPECT_EQ(import_rise(root, tmp / "o4", opt).episodes, 2);
  // A depth image of another size than its colour image.
  stdfs::path depth_dir = root / "train" / "scene_0000" / "cam_750612070851" / "depth";
  stdfs::path one = *stdfs::directory_iterator(depth_dir);
  cv::imwrite(one.string(), cv::Mat(24, 32, CV_16UC1, cv::Scalar(700)));
  std::string e = error_of(root, tmp / "o5", opt);
  EXPECT_NE(e.find("depth is 32x24 but colour is 64x48"), std::string::npos) << e;
  // A missing split folder names the ones present.
  stdfs::remove_all(root / "val");
  opt.split = "val";
  e = error_of(root, tmp / "o6", opt);
  EXPECT_NE(e.find("no 'val' folder (RISE folders here: train, all)"), std::string::npos) << e;
}

TEST(ImportRise, DepthScaleFollowsRisesSerialRule) {
  EXPECT_DOUBLE_EQ(rise_depth_scale("750612070851"), 0.001);
  EXPECT_DOUBLE_EQ(rise_depth_scale("f0220485"), 0.00025);
  EXPECT_DOUBLE_EQ(rise_depth_scale("00f12"), 0.00025);  // anywhere in the serial, as RISE's 'f' in cam_id
}

TEST(Pickle, RefusesTruncatedAndUnknownOpcodes) {
  EXPECT_THROW(pickle::parse(std::string("\x80\x03}q\x00", 5), "t"), Error);   // no STOP
  EXPECT_THROW(pickle::parse(std::string("\x80\x03I1\n.", 6), "t"), Error);     // text INT opcode
  // pickle.dumps([1, 1.5], protocol=3)
  auto v = pickle::parse(std::string("\x80\x03]q\x00(K\x01G?\xf8\x00\x00\x00\x00\x00\x00" "e.", 19), "t");
  EXPECT_EQ(v->numbers("t"), (std::vector<double>{1.0, 1.5}));
}

}  // namespace
}  // namespace dq::episode
