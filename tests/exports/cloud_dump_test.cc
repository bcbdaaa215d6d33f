// The clouds a policy sees, dumped as PLY (cli/cloud_dump.h, exports/ply.h) and read back by PCL's
// own PLY reader: dq deploy --dump-clouds (every observation, checked against the cloud recomputed
// from the rollout's recorded images) and dq train --dump-clouds N (the first N training samples).
#include <gtest/gtest.h>

#include <algorithm>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "data_formats/episode.h"
#include "deploy/policy_runner.h"
#include "exports/ply.h"
#include "perception/voxel.h"
#include "tests/deploy/tiny_run.h"
#include "tests/exports/pcl_read.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::run_dq;
using nlohmann::json;

class CloudDump : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new dq::testing::TempDir("dq-cloud-dump");
    std::string err;
    ASSERT_TRUE(dq::testing::make_tiny_run(dir_->path(), &err)) << err;
  }
  static void TearDownTestSuite() { delete dir_; }
  static dq::testing::TempDir* dir_;
};
dq::testing::TempDir* CloudDump::dir_ = nullptr;

TEST(Ply, WritesWhatPclReads) {
  dq::testing::TempDir d;
  perception::PointCloud c;
  c.xyz.resize(3, 3);
  c.rgb.resize(3, 3);
  c.xyz << 0.1f, 0.2f, 0.3f, -1, 2, 3.5f, 0, 0, 0;
  c.rgb << 1, 0, 0, 0, 0.5f, 1, 0.2f, 0.2f, 0.2f;
  exports::write_ply(d / "c.ply", c, "three points");
  std::vector<float> p;
  std::string err;
  ASSERT_TRUE(dq::testing::pcl_read_ply((d / "c.ply").string(), &p, &err)) << err;
  ASSERT_EQ(p.size(), 18u);
  EXPECT_FLOAT_EQ(p[6 + 2], 3.5f);
  EXPECT_EQ(p[3], 255);
  EXPECT_EQ(p[6 + 4], 128);
  const auto back = exports::read_ply(d / "c.ply");
  EXPECT_EQ(back.size(), 3);
  EXPECT_FLOAT_EQ(back.xyz(1, 0), -1.f);
  perception::Box box;
  box.min = {0, -0.5f, 0.1f};
  box.max = {0.8f, 0.5f, 0.6f};
  exports::write_box_ply(d / "box.ply", box);
  const std::string t = fs::read_file(d / "box.ply");
  EXPECT_NE(t.find("element vertex 8"), std::string::npos);
  EXPECT_NE(t.find("element edge 12"), std::string::npos);
  ASSERT_TRUE(dq::testing::pcl_read_ply((d / "box.ply").string(), &p, &err)) << err;
  ASSERT_EQ(p.size(), 8u * 6);
  EXPECT_FLOAT_EQ(p[7 * 6 + 0], 0.8f);  // corner 7: the max corner
  EXPECT_FLOAT_EQ(p[7 * 6 + 2], 0.6f);
}

TEST_F(CloudDump, DeployDumpsEveryObservationAsThePolicySawIt) {
  const auto d = dir_->path();
  const auto clouds = d / "deploy_clouds", rec = d / "rollout";
  auto r = run_dq({"deploy", "--backend", "sim", "--task", "pick_place", "--ckpt", (d / "run").string(), "--seed", "5",
                   "--steps", "5", "--replan", "2", "--inference", "sync", "--record", rec.string(), "--dump-clouds",
                   clouds.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const json idx = json::parse(fs::read_file(clouds / "clouds.json"));
  ASSERT_EQ(idx["clouds"].size(), 3u);  // ticks 0, 2, 4
  EXPECT_EQ(idx["clouds"][1]["file"], "obs_00002.ply");
  EXPECT_EQ(idx["clouds"][1]["tick"], 2);
  // The box: the run's crop.
  deploy::PolicyRunner runner((d / "run").string());
  const auto& cc = runner.cloud_config();
  std::vector<float> box;
  std::string err;
  ASSERT_TRUE(dq::testing::pcl_read_ply((clouds / "workspace_box.ply").string(), &box, &err)) << err;
  EXPECT_FLOAT_EQ(box[0], cc.workspace.min[0]);
  EXPECT_FLOAT_EQ(box[7 * 6 + 2], cc.workspace.max[2]);
  // Tick 0's cloud, recomputed from the recorded frame 0: the same voxels.
  auto ep = episode::Episode::open(rec / episode::Dataset::open(rec).episodes().front().name);
  std::vector<int> cams;
  for (size_t c = 0; c < ep.meta().cameras.size(); ++c)
    if (cc.cameras.empty() || std::find(cc.cameras.begin(), cc.cameras.end(), ep.meta().cameras[c].name) != cc.cameras.end())
      cams.push_back(static_cast<int>(c));
  const auto want = perception::voxelize(perception::episode_cloud(ep, 0, cc.workspace, cc.backproject, cams), cc.voxel_size);
  std::vector<float> got;
  ASSERT_TRUE(dq::testing::pcl_read_ply((clouds / "obs_00000.ply").string(), &got, &err)) << err;
  ASSERT_EQ(static_cast<int64_t>(got.size() / 6), want.size());
  EXPECT_EQ(idx["clouds"][0]["points"], want.size());
  ASSERT_GT(want.size(), 50);
  double max_err = 0, max_rgb = 0;
  for (int64_t i = 0; i < want.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      max_err = std::max<double>(max_err, std::abs(got[6 * i + k] - want.xyz(i, k)));
      max_rgb = std::max<double>(max_rgb, std::abs(got[6 * i + 3 + k] - want.rgb(i, k) * 255));
      EXPECT_TRUE(cc.workspace.contains(Eigen::Vector3f(got[6 * i], got[6 * i + 1], got[6 * i + 2])));
    }
  EXPECT_LT(max_err, 1e-5);  // metres
  EXPECT_LE(max_rgb, 1.0);   // colour levels (rounding)
  // Not with --replay (refused in one line).
  auto bad = run_dq({"deploy", "--ckpt", (d / "run").string(), "--replay", (d / "data" / "ep_000000").string(),
                     "--dump-clouds", (d / "x").string()});
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("--dump-clouds"), std::string::npos) << bad.err;
  // A DIR that cannot be made (under a regular file): one line naming it, before the run.
  const auto unwritable = d / "run" / "run.json" / "clouds";
  bad = run_dq({"deploy", "--backend", "sim", "--task", "pick_place", "--ckpt", (d / "run").string(), "--steps", "2",
                "--dump-clouds", unwritable.string()});
  EXPECT_EQ(bad.code, 1);
  const auto at = bad.err.find(": error: ");  // the error's line (info lines may come before it)
  ASSERT_NE(at, std::string::npos) << bad.err;
  const std::string line = bad.err.substr(at, bad.err.find('\n', at) - at);
  EXPECT_NE(line.find(unwritable.string()), std::string::npos) << bad.err;
  EXPECT_EQ(bad.err.find('\n', at), bad.err.size() - 1) << bad.err;  // nothing after it
}

TEST_F(CloudDump, TrainDumpsTheFirstSamplesAsTheNetworkGetsThem) {
  const auto d = dir_->path();
  const auto run = d / "run_dump";
  auto r = run_dq({"train", "--data", (d / "data").string(), "--quant", (d / "quant").string(), "--hand", "code", "--out",
                   run.string(), "--epochs", "1", "--batch-size", "2", "--dump-clouds", "3", "--set", "data.voxel_size=0.02",
                   "--set", "data.horizon=8", "--set", "augment.enabled=true", "--set", "data.val_fraction=0", "--set",
                   "policy.encoder.init_dim=8", "--set", "policy.encoder.planes=[8, 16]", "--set",
                   "policy.encoder.out_channels=32", "--set", "policy.transformer.d_model=32", "--set",
                   "policy.transformer.heads=4", "--set", "policy.transformer.encoder_layers=1", "--set",
                   "policy.transformer.dim_feedforward=64", "--set", "policy.unet.down_dims=[32]", "--set",
                   "policy.unet.n_groups=4", "--set", "policy.unet.step_embed_dim=16"});
  ASSERT_EQ(r.code, 0) << r.err;
  const json idx = json::parse(fs::read_file(run / "clouds" / "clouds.json"));
  ASSERT_EQ(idx["clouds"].size(), 3u);  // two batches of 2: the first three samples
  EXPECT_FALSE(stdfs::exists(run / "clouds" / "sample_0003.ply"));
  for (int k = 0; k < 3; ++k) {
    SCOPED_TRACE(k);
    std::vector<float> p;
    std::string err;
    ASSERT_TRUE(dq::testing::pcl_read_ply((run / "clouds" / fmt::format("sample_{:04d}.ply", k)).string(), &p, &err)) << err;
    EXPECT_EQ(static_cast<int64_t>(p.size() / 6), idx["clouds"][k]["points"].get<int64_t>());
    EXPECT_GT(p.size(), 50u * 6);
    double rgb = 0;
    for (size_t i = 0; i < p.size(); i += 6) rgb += p[i + 3] + p[i + 4] + p[i + 5];
    EXPECT_GT(rgb, 0);  // colours kept
    EXPECT_EQ(idx["clouds"][k]["epoch"], 0);
  }
  EXPECT_TRUE(stdfs::exists(run / "clouds" / "workspace_box.ply"));
}

TEST(CloudDumpUsage, TrainRefusesANonPositiveCountInOneLine) {
  for (const char* n : {"0", "-2"}) {
    auto r = run_dq({"train", "--data", "nowhere", "--out", "nowhere_run", "--dump-clouds", n});
    EXPECT_EQ(r.code, 2) << n;
    EXPECT_NE(r.err.find("--dump-clouds"), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
}

}  // namespace
}  // namespace dq
