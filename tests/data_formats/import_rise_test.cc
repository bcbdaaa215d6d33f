// Import of the public RISE layout, on a fixture written by numpy/PIL (make_rise_fixture.py),
// with pickled extrinsics of several pickle protocols, and refusal of a malicious pickle.
#include "data_formats/import_rise.h"

#include <gtest/gtest.h>

#include <cstdlib>

#include <nlohmann/json.hpp>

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

stdfs::path make_fixture(const dq::testing::TempDir& tmp, int protocol) {
  stdfs::path root = tmp / ("rise_p" + std::to_string(protocol));
  std::string cmd = std::string(DQ_PYTHON) + " " + dq::testing::source_path("tests/data_formats/make_rise_fixture.py").string() +
                    " " + root.string() + " " + std::to_string(protocol);
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  return root;
}

class ImportRise : public ::testing::TestWithParam<int> {};

TEST_P(ImportRise, ImportsCalibratedEpisodes) {
  dq::testing::TempDir tmp;
  stdfs::path root = make_fixture(tmp, GetParam());
  auto expected = nlohmann::json::parse(fs::read_file(root / "expected.json"));
  RiseImportOptions opt;
  opt.task = "collect_toy";
  opt.intrinsics["104122061850"] = {410, 411, 32, 24};  // the other camera's come from intrinsics.npy
  auto rep = import_rise(root, tmp / "out", opt);
  EXPECT_EQ(rep.episodes, 2);
  EXPECT_EQ(rep.unmatched_images, 0);

  auto ds = Dataset::open(tmp / "out");
  ASSERT_EQ(ds.episodes().size(), 2u);
  for (size_t e = 0; e < 2; ++e) {
    EXPECT_TRUE(validate(ds.episode_dir(e)).clean());
    Episode ep = ds.episode(e);
    const auto& want = expected["episodes"][e];
    ASSERT_EQ(ep.num_frames(), want["frames"].get<int64_t>()) << "episode " << e;
    EXPECT_EQ(ep.meta().task, "collect_toy");
    EXPECT_EQ(ep.meta().source, "import-rise");
    ASSERT_EQ(ep.meta().cameras.size(), 2u);  // the in-hand camera is not imported
    for (int c = 0; c < 2; ++c) {
      const auto& ci = ep.meta().cameras[c];
      auto want_T = expected["cameras"][ci.serial]["base_T_cam"].get<std::vector<double>>();
      for (int k = 0; k < 16; ++k) EXPECT_NEAR(ci.base_T_cam[k], want_T[k], 1e-9) << ci.serial << " " << k;
    }
    EXPECT_DOUBLE_EQ(ep.meta().cameras[1].K[0], 400.0);  // 750612070851 from intrinsics.npy
    EXPECT_DOUBLE_EQ(ep.meta().cameras[0].K[0], 410.0);  // from the option
    for (int64_t i = 0; i < ep.num_frames(); ++i) {
      auto tcp = want["tcp"][i].get<std::vector<double>>();
      for (int k = 0; k < 7; ++k) EXPECT_DOUBLE_EQ(ep.frame(i).tcp[k], tcp[k]);
      auto next = want["tcp"][std::min<int64_t>(i + 1, ep.num_frames() - 1)].get<std::vector<double>>();
      EXPECT_DOUBLE_EQ(ep.frame(i).action_tcp[0], next[0]);
    }
    auto grip = npy::to_doubles(npy::parse(read_derived(ep, "gripper_width"), "g"), "g");
    auto want_grip = want["gripper"].get<std::vector<double>>();
    ASSERT_EQ(grip.size(), want_grip.size());
    for (size_t i = 0; i < grip.size(); ++i) EXPECT_NEAR(grip[i], want_grip[i], 1e-12);
  }
  const auto& px = expected["pixel"];
  Episode ep = ds.episode(px["episode"].get<size_t>());
  int cam = ep.meta().cameras[0].serial == px["serial"] ? 0 : 1;
  auto img = ep.images(px["frame"].get<int64_t>(), cam);
  auto bgr = img.color.at<cv::Vec3b>(3, 5);
  auto rgb = px["rgb_at_5_3"].get<std::vector<int>>();
  EXPECT_EQ((std::vector<int>{bgr[2], bgr[1], bgr[0]}), rgb);
  EXPECT_EQ(img.depth.at<uint16_t>(3, 5), px["depth_at_5_3"].get<int>());
  EXPECT_TRUE(stdfs::exists(tmp / "out" / "provenance.json"));
}

INSTANTIATE_TEST_SUITE_P(PickleProtocols, ImportRise, ::testing::Values(2, 3, 4, 5));

TEST(ImportRiseErrors, MaliciousPickleIsRefusedNotRun) {
  dq::testing::TempDir tmp;
  stdfs::path root = make_fixture(tmp, 3);
  stdfs::remove("/tmp/dq-evil-pickle-ran");
  try {
    import_rise(root / "evil", tmp / "out2", {});
    FAIL() << "malicious pickle accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("posix.system"), std::string::npos) << e.what();
    EXPECT_NE(e.where().find("extrinsics.npy"), std::string::npos) << e.where();
  }
  EXPECT_FALSE(stdfs::exists("/tmp/dq-evil-pickle-ran"));
}

TEST(ImportRiseErrors, MissingIntrinsicsAreNamed) {
  dq::testing::TempDir tmp;
  stdfs::path root = make_fixture(tmp, 3);
  try {
    import_rise(root, tmp / "out3", {});
    FAIL() << "imported without intrinsics";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--intrinsics 104122061850"), std::string::npos) << e.what();
  }
  EXPECT_THROW(import_rise(tmp / "nothing", tmp / "out4", {}), Error);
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
