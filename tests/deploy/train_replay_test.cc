// The product end to end on real (simulated) observations: two scripted pick_place
// demonstrations are collected, quantized and re-indexed; `dq train` fits a small DQ-RISE policy
// (the sim recipe's choices: two-level UNet, x0 prediction, table cropped) to them; and
// `dq deploy --replay` on a training episode — the deploy path: camera frames -> cloud ->
// PolicyRunner -> decode -> command — must reproduce the recorded actions: the TCP within a
// couple of centimetres on average and the re-indexed hand code on almost every step. The
// scene tells the frames apart (the arm and the toy move in the cloud), so a policy that
// ignored its input and learned the average chunk would fail here. Then `dq export --half`
// packages it, and the package replays the same.
#include <gtest/gtest.h>

#include <cstdio>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

using dq::testing::run_dq;
using nlohmann::json;

// The tiny recipe both tests train with (the sim recipe's choices at a small size).
std::vector<std::string> tiny_recipe() {
  std::vector<std::string> a;
  for (const char* s :
       {"data.voxel_size=0.01", "data.workspace_min=[0.15,-0.45,0.005]", "data.horizon=8", "augment.enabled=false",
        "data.val_fraction=0", "train.lr=0.001", "train.warmup_steps=20", "train.save_every=100",
        "policy.encoder.init_dim=16", "policy.encoder.planes=[16,32,64]", "policy.encoder.out_channels=64",
        "policy.transformer.d_model=64", "policy.transformer.heads=4", "policy.transformer.encoder_layers=1",
        "policy.transformer.dim_feedforward=128", "policy.transformer.dropout=0", "policy.unet.down_dims=[32,64]",
        "policy.unet.n_groups=4", "policy.unet.step_embed_dim=32", "policy.diffusion.num_inference_steps=10",
        "policy.diffusion.prediction_type=sample"}) {
    a.push_back("--set");
    a.push_back(s);
  }
  return a;
}

TEST(TrainReplay, PolicyReproducesItsTrainingEpisodeThroughDeploy) {
  dq::testing::TempDir dir("dq-train-replay");
  const auto d = dir.path();
  auto r = run_dq({"collect", "--task", "pick_place", "--episodes", "2", "--seed", "0", "--resolution", "64x48", "--out",
                   (d / "data").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  r = run_dq({"quantize", (d / "data").string(), "-o", (d / "quant").string(), "--epochs", "200", "--layers", "2",
              "--codes", "2"});
  ASSERT_EQ(r.code, 0) << r.err;
  r = run_dq({"reindex", (d / "data").string(), "-q", (d / "quant").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  std::vector<std::string> train = {"train", "--data", (d / "data").string(), "--quant", (d / "quant").string(),
                                    "--hand", "code", "--out", (d / "run").string(), "--epochs", "100",
                                    "--batch-size", "16"};
  for (const auto& a : tiny_recipe()) train.push_back(a);
  r = run_dq(train);
  ASSERT_EQ(r.code, 0) << r.err;
  r = run_dq({"deploy", "--replay", (d / "data" / "ep_000000").string(), "--ckpt", (d / "run").string(), "--replan",
              "4", "--out", (d / "replay").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const json rep = json::parse(fs::read_file(d / "replay" / "replay_report.json"));
  const double pos = rep.at("tcp_position_error_mm").get<double>();
  const double rot = rep.at("tcp_rotation_error_deg").get<double>();
  const double code = rep.at("hand_code_accuracy").get<double>();
  SCOPED_TRACE(::testing::Message() << "replay: " << pos << " mm, " << rot << " deg, hand code " << 100 * code << "%");
  // Measured when this test was written: 11.2 mm, 2.7 deg, 97.5% (epsilon prediction with the
  // same budget: 111.5 mm, 55.8 deg, 35.6%).
  EXPECT_LT(pos, 25.0);
  EXPECT_LT(rot, 6.0);
  EXPECT_GE(code, 0.85);
  EXPECT_GT(rep.at("actions_compared").get<int>(), 100);

  // dq export --half: a self-contained folder, half the size, that replays the same within 1 mm.
  r = run_dq({"export", (d / "run").string(), "-o", (d / "exported").string(), "--half"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_LT(std::filesystem::file_size(d / "exported" / "policy.safetensors"),
            std::filesystem::file_size(d / "run" / "policy.safetensors") * 6 / 10);
  std::filesystem::rename(d / "run", d / "run_moved");  // the export needs nothing of the run
  r = run_dq({"deploy", "--replay", (d / "data" / "ep_000000").string(), "--ckpt", (d / "exported").string(),
              "--replan", "4", "--out", (d / "replay_exported").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const json rep2 = json::parse(fs::read_file(d / "replay_exported" / "replay_report.json"));
  EXPECT_NEAR(rep2.at("tcp_position_error_mm").get<double>(), pos, 1.0);
  EXPECT_NEAR(rep2.at("hand_code_accuracy").get<double>(), code, 0.05);
}

// A 1-DoF gripper dataset, as dq data import-rise writes one (meta.json hand "gripper", the
// width action in derived/action_gripper, joints and hand joints zero): here two scripted
// pick_place demonstrations rewritten that way, the gripper closing as the index finger does.
// dq train --hand raw fits a 1-D gripper action (not six zero joints), deploy --replay must
// reproduce the recorded widths, and closed-loop deploy refuses the policy (the sim hand has
// six joints).
TEST(TrainReplay, GripperDatasetTrainsAGripperAction) {
  dq::testing::TempDir dir("dq-train-gripper");
  const auto d = dir.path();
  auto r = run_dq({"collect", "--task", "pick_place", "--episodes", "2", "--seed", "0", "--resolution", "64x48", "--out",
                   (d / "sim").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  auto sim = episode::Dataset::open(d / "sim");
  double lo = 1e9, hi = -1e9;
  for (size_t e = 0; e < sim.episodes().size(); ++e) {
    episode::Episode src = sim.episode(e);
    episode::Meta meta = src.meta();
    meta.hand = "gripper";
    meta.source = "import-rise";
    const std::filesystem::path out = d / "data" / src.dir().filename();
    std::vector<double> width;
    {
      episode::Writer w(out, meta);
      for (int64_t i = 0; i < src.num_frames(); ++i) {
        episode::Frame f = src.frame(i);
        width.push_back(0.095 * (1 - f.action_hand[1] / 1.57));
        f.hand.fill(0.0);
        f.action_hand.fill(0.0);
        std::vector<episode::CameraFrame> imgs(meta.cameras.size());
        for (size_t c = 0; c < imgs.size(); ++c) imgs[c] = src.images(i, static_cast<int>(c));
        w.append(f, imgs);
      }
      w.close(src.annotations());
    }
    for (double x : width) lo = std::min(lo, x), hi = std::max(hi, x);
    episode::write_derived(episode::Episode::open(out), "action_gripper",
                           npy::serialize(npy::from_doubles(width, {static_cast<int64_t>(width.size())})), {});
  }
  episode::Dataset::write_index(d / "data");
  ASSERT_GT(hi - lo, 0.05) << "the gripper should open and close in these demonstrations";

  // The code schemes have no hand joints to quantize here.
  r = run_dq({"train", "--data", (d / "data").string(), "--hand", "code", "--quant", (d / "none").string(), "--out",
              (d / "bad").string(), "--epochs", "1"});
  EXPECT_NE(r.code, 0);
  std::vector<std::string> train = {"train", "--data", (d / "data").string(), "--hand", "raw", "--out",
                                    (d / "run").string(), "--epochs", "100", "--batch-size", "16"};
  for (const auto& a : tiny_recipe()) train.push_back(a);
  r = run_dq(train);
  ASSERT_EQ(r.code, 0) << r.err;
  const json pj = json::parse(fs::read_file(d / "run" / "policy.json"));
  EXPECT_EQ(pj.at("hand_dim").get<int>(), 1);
  const json rj = json::parse(fs::read_file(d / "run" / "run.json"));
  EXPECT_EQ(rj.at("normalization").at("hand_min").size(), 1u);

  r = run_dq({"deploy", "--replay", (d / "data" / "ep_000000").string(), "--ckpt", (d / "run").string(), "--replan",
              "4", "--out", (d / "replay").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const json rep = json::parse(fs::read_file(d / "replay" / "replay_report.json"));
  const double pos = rep.at("tcp_position_error_mm").get<double>();
  const double grip = rep.at("gripper_error_mm").get<double>();
  SCOPED_TRACE(::testing::Message() << "replay: " << pos << " mm TCP, gripper " << grip << " mm of a "
                                    << 1000 * (hi - lo) << " mm range");
  std::printf("gripper policy replay: TCP %.1f mm, gripper %.2f mm (range %.1f mm)\n", pos, grip, 1000 * (hi - lo));
  EXPECT_FALSE(rep.contains("hand_joint_error_rad"));
  EXPECT_EQ(rep.at("gripper_steps").get<int>(), rep.at("actions_compared").get<int>());
  // Measured when this test was written: 12.2 mm TCP, gripper 1.65 mm of an 87 mm range.
  EXPECT_LT(pos, 25.0);
  EXPECT_LT(grip, 0.1 * 1000 * (hi - lo));

  r = run_dq({"deploy", "--ckpt", (d / "run").string(), "--task", "pick_place", "--steps", "5", "--inference", "sync"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("1-D gripper action"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace dq
