// dq train end to end on tiny synthetic episodes: the loss falls, checkpoints and run.json are
// written, a resumed run reproduces the loss curve of an uninterrupted one, bad inputs refused.
#include "trainers/policy_trainer.h"

#include <gtest/gtest.h>

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/run_seal.h"
#include "policy/policy.h"
#include "tests/testing/testing.h"
#include "tests/trainers/train_fixture.h"

namespace dq::trainers {
namespace {

namespace stdfs = std::filesystem;
using nlohmann::json;
using testing::tiny;
using testing::write_dataset;

TEST(Train, LossFallsAndRunFolderIsComplete) {
  dq::testing::TempDir tmp;
  write_dataset(tmp / "ds", 3);
  auto s = train_policy(tiny(tmp / "ds", tmp / "run", 60));
  EXPECT_EQ(s.epochs_run, 60);
  EXPECT_LT(s.last_loss, 0.6 * s.first_loss) << s.first_loss << " -> " << s.last_loss;
  for (const char* f : {"run.json", "train_config.json", "provenance.json", "policy.safetensors", "policy.json", "loss.csv",
                        "loss.png", "checkpoints/epoch_0059/state.safetensors"})
    EXPECT_TRUE(stdfs::exists(tmp / "run" / f)) << f;
  auto run = nlohmann::json::parse(fs::read_file(tmp / "run" / "run.json"));
  EXPECT_EQ(run["hand"], "raw");
  EXPECT_NEAR(run["normalization"]["xyz_max"][0].get<double>(), 0.44, 1e-9);
  auto p = policy::Policy::load((tmp / "run" / "policy.safetensors").string());
  EXPECT_EQ(p->config().horizon, 4);
}

TEST(Train, ResumeGivesTheSameLossCurve) {
  dq::testing::TempDir tmp;
  write_dataset(tmp / "ds", 3);
  train_policy(tiny(tmp / "ds", tmp / "full", 4));
  auto part = tiny(tmp / "ds", tmp / "part", 4);
  part.stop_after_epochs = 1;  // interrupted after epoch 0 (checkpointed), resumed twice
  train_policy(part);
  TrainOptions r;
  r.resume = (tmp / "part").string();
  r.stop_after_epochs = 2;
  train_policy(r);
  r.stop_after_epochs = 0;
  train_policy(r);
  EXPECT_EQ(fs::read_file(tmp / "part" / "loss.csv"), fs::read_file(tmp / "full" / "loss.csv"));
  EXPECT_TRUE(fs::read_file(tmp / "part" / "policy.safetensors") == fs::read_file(tmp / "full" / "policy.safetensors"))
      << "final weights differ";
}

TEST(Train, RefusesBadInputs) {
  dq::testing::TempDir tmp;
  write_dataset(tmp / "ds", 2);
  auto o = tiny(tmp / "ds", tmp / "run", 1);
  o.hand = "code";
  EXPECT_THROW(train_policy(o), UsageError);  // code needs --quant
  o.quant = (tmp / "noquant").string();
  fs::make_dirs(o.quant);
  try {
    train_policy(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("dq reindex"), std::string::npos) << e.what();
  }
  o = tiny(tmp / "ds", tmp / "run2", 1);
  o.overrides.push_back("train.bogus=1");
  EXPECT_THROW(train_policy(o), UsageError);
  o = tiny(tmp / "ds", tmp / "run3", 1);
  train_policy(o);
  EXPECT_THROW(train_policy(o), Error);  // run folder exists
  TrainOptions r;
  r.resume = (tmp / "run3").string();
  r.overrides = {"train.lr=1"};
  EXPECT_THROW(train_policy(r), UsageError);  // a resume cannot change the configuration
}

TEST(Train, BuiltInConfigsAndRunTimeSettings) {
  for (const char* name : {"small", "default", "sim"}) {
    TrainOptions o;
    o.config = name;
    json c = resolve_train_config(o);
    EXPECT_TRUE(c.contains("deploy")) << name;
  }
  TrainOptions o;
  o.config = "sim";
  json c = resolve_train_config(o);
  EXPECT_EQ(c["deploy"]["ensemble"], "act");
  EXPECT_EQ(c["deploy"]["replan_every"], 2);
  EXPECT_EQ(c["policy"]["diffusion"]["prediction_type"], "sample");
  for (const char* bad : {"deploy.ensemble=median", "deploy.replan_every=0", "deploy.replan_every=17",
                          "deploy.inference_steps=-1"}) {
    o.overrides = {bad};
    EXPECT_THROW(resolve_train_config(o), Error) << bad;
  }
  // The recorded run-time settings reach run.json.
  dq::testing::TempDir tmp;
  write_dataset(tmp / "ds", 2);
  auto t = tiny(tmp / "ds", tmp / "run", 1);
  t.overrides.push_back("deploy.ensemble=avg");
  t.overrides.push_back("deploy.replan_every=2");
  train_policy(t);
  json run = json::parse(fs::read_file(tmp / "run" / "run.json"));
  EXPECT_EQ(run["deploy"]["ensemble"], "avg");
  EXPECT_EQ(run["deploy"]["replan_every"], 2);
  EXPECT_FALSE(run.value("weights_sha256", "").empty());
  EXPECT_EQ(run["weights_sha256"], sha256_file((tmp / "run" / "policy.safetensors").string()));
  EXPECT_TRUE(run_seal_ok(run));  // sealed: run_sha256 over its content and the weights' hash
  EXPECT_NO_THROW(read_sealed_run(tmp / "run"));
  // Every checkpoint is a deployable run of its own.
  for (const auto& e : stdfs::directory_iterator(tmp / "run" / "checkpoints")) {
    json ck = json::parse(fs::read_file(e.path() / "run.json"));
    EXPECT_EQ(ck["weights_sha256"], sha256_file((e.path() / ck["weights"].get<std::string>()).string()));
    EXPECT_NO_THROW(read_sealed_run(e.path())) << e.path();
  }
}

}  // namespace
}  // namespace dq::trainers
