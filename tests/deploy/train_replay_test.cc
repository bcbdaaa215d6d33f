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

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

using dq::testing::run_dq;
using nlohmann::json;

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
  for (const char* s :
       {"data.voxel_size=0.01", "data.workspace_min=[0.15,-0.45,0.005]", "data.horizon=8", "augment.enabled=false",
        "data.val_fraction=0", "train.lr=0.001", "train.warmup_steps=20", "train.save_every=100",
        "policy.encoder.init_dim=16", "policy.encoder.planes=[16,32,64]", "policy.encoder.out_channels=64",
        "policy.transformer.d_model=64", "policy.transformer.heads=4", "policy.transformer.encoder_layers=1",
        "policy.transformer.dim_feedforward=128", "policy.transformer.dropout=0", "policy.unet.down_dims=[32,64]",
        "policy.unet.n_groups=4", "policy.unet.step_embed_dim=32", "policy.diffusion.num_inference_steps=10",
        "policy.diffusion.prediction_type=sample"}) {
    train.push_back("--set");
    train.push_back(s);
  }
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

}  // namespace
}  // namespace dq
