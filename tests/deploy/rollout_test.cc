// The pipeline's last stages on the simulator: a tiny policy trained on two scripted
// demonstrations runs a short closed-loop rollout that is recorded as a valid episode; an
// evaluation protocol runs, and resumes where it stopped.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "data_formats/episode.h"
#include "data_formats/validate.h"
#include "deploy/protocol.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::run_dq;

class Rollout : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new dq::testing::TempDir("dq-rollout");
    const auto d = dir_->path();
    auto r = run_dq({"collect", "--task", "pick_place", "--episodes", "2", "--resolution", "64x48", "--out", (d / "data").string()});
    ASSERT_EQ(r.code, 0) << r.err;
    r = run_dq({"quantize", (d / "data").string(), "-o", (d / "quant").string(), "--epochs", "40", "--kmeans-restarts", "1"});
    ASSERT_EQ(r.code, 0) << r.err;
    r = run_dq({"reindex", (d / "data").string(), "-q", (d / "quant").string()});
    ASSERT_EQ(r.code, 0) << r.err;
    r = run_dq({"train", "--data", (d / "data").string(), "--quant", (d / "quant").string(), "--hand", "code", "--out",
                (d / "run").string(), "--epochs", "1", "--batch-size", "8", "--set", "data.voxel_size=0.02", "--set",
                "data.horizon=8", "--set", "augment.enabled=false", "--set", "data.val_fraction=0",
                "--set", "policy.encoder.init_dim=8", "--set", "policy.encoder.planes=[8, 16]", "--set",
                "policy.encoder.out_channels=32", "--set", "policy.transformer.d_model=32", "--set",
                "policy.transformer.heads=4", "--set", "policy.transformer.encoder_layers=1", "--set",
                "policy.transformer.dim_feedforward=64", "--set", "policy.unet.down_dims=[32]", "--set",
                "policy.unet.n_groups=4", "--set", "policy.unet.step_embed_dim=16", "--set",
                "policy.diffusion.num_inference_steps=4"});
    ASSERT_EQ(r.code, 0) << r.err;
  }
  static void TearDownTestSuite() { delete dir_; }
  static dq::testing::TempDir* dir_;
};
dq::testing::TempDir* Rollout::dir_ = nullptr;

TEST_F(Rollout, ShortSimRolloutRecordsAValidEpisode) {
  const auto d = dir_->path();
  auto r = run_dq({"deploy", "--backend", "sim", "--task", "pick_place", "--ckpt", (d / "run").string(), "--seed", "77",
                   "--steps", "10", "--replan", "4", "--width", "64", "--height", "48", "--record",
                   (d / "rollouts").string(), "--out", (d / "deploy").string(), "--inference", "sync"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("10 ticks, 3 policy calls (sync inference)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("missed deadlines"), std::string::npos) << r.out;
  auto v = episode::validate(d / "rollouts" / "ep_000000");
  EXPECT_TRUE(v.clean()) << (v.problems.empty() ? "" : v.problems[0].what);
  auto ep = episode::Episode::open(d / "rollouts" / "ep_000000");
  EXPECT_EQ(ep.num_frames(), 10);
  EXPECT_EQ(ep.meta().source, "sim");
  EXPECT_EQ(ep.meta().cameras.size(), 2u);
  EXPECT_TRUE(episode::has_derived(ep, "executed_code"));
  auto rep = nlohmann::json::parse(fs::read_file(d / "deploy" / "deploy_report.json"));
  EXPECT_EQ(rep["steps"], 10);
  EXPECT_GE(rep["latency"]["inference"]["median_ms"].get<double>(), 0.0);
  // The default, async inference with real-time pacing, recording too (the recorder's encoder
  // and the policy then share the thread pool from two threads).
  r = run_dq({"deploy", "--backend", "sim", "--task", "pick_place", "--ckpt", (d / "run").string(), "--seed", "77",
              "--steps", "10", "--replan", "4", "--width", "64", "--height", "48", "--record", (d / "rollouts").string(),
              "--out", (d / "deploy_async").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("(async inference)"), std::string::npos) << r.out;
  auto arep = nlohmann::json::parse(fs::read_file(d / "deploy_async" / "deploy_report.json"));
  EXPECT_EQ(arep["steps"], 10);
  EXPECT_EQ(arep["inference_mode"], "async");
  EXPECT_EQ(arep["observations"], 3);
  EXPECT_TRUE(episode::validate(d / "rollouts" / "ep_000001").clean());
  // Offline replay of a demonstration through the policy.
  r = run_dq({"deploy", "--replay", (d / "data" / "ep_000000").string(), "--ckpt", (d / "run").string(), "--replan", "8"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("TCP position error"), std::string::npos) << r.out;
}

TEST_F(Rollout, EvalProtocolResumes) {
  const auto d = dir_->path();
  fs::atomic_write(d / "proto.yaml", "task: pick_place\ntrials: 2\nseed_start: 500\nphases: [grasp, place]\nmax_steps: 6\n"
                                     "policies:\n  - {name: tiny, ckpt: " + (d / "run").string() + "}\n");
  std::vector<std::string> args = {"eval", (d / "proto.yaml").string(), "--out", (d / "eval").string(), "--width", "64",
                                   "--height", "48"};
  auto r = run_dq(args);
  ASSERT_EQ(r.code, 0) << r.err;
  auto p = deploy::load_protocol((d / "proto.yaml").string());
  ASSERT_EQ(deploy::read_trials(d / "eval", p).size(), 2u);
  EXPECT_TRUE(stdfs::exists(d / "eval" / "results.md"));
  EXPECT_NE(fs::read_file(d / "eval" / "results.csv").find("tiny,grasp,"), std::string::npos);
  // Interrupted: trial 1 never written. The rerun runs only that trial and leaves trial 0 alone.
  std::string t0 = fs::read_file(deploy::trial_path(d / "eval", "tiny", 0));
  stdfs::remove(deploy::trial_path(d / "eval", "tiny", 1));
  r = run_dq(args);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("resuming: 1 trials done, 1 to run"), std::string::npos) << r.err;
  EXPECT_EQ(fs::read_file(deploy::trial_path(d / "eval", "tiny", 0)), t0);
  EXPECT_TRUE(stdfs::exists(deploy::trial_path(d / "eval", "tiny", 1)));
}

}  // namespace
}  // namespace dq
