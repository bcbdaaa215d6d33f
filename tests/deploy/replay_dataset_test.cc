// dq deploy --replay over a dataset: every episode (or a split's part) through the policy, a
// per-episode table, the mean over all actions, and replay_report.json with the single-episode
// field names at the top level.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "core/run_seal.h"
#include "tests/deploy/tiny_run.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::run_dq;
using nlohmann::json;

class ReplayDataset : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new dq::testing::TempDir("dq-replay-dataset");
    std::string err;
    ASSERT_TRUE(dq::testing::make_tiny_run(dir_->path(), &err)) << err;
    auto r = run_dq({"data", "split", (dir_->path() / "data").string(), "--val", "0.5", "--name", "half"});
    ASSERT_EQ(r.code, 0) << r.err;
  }
  static void TearDownTestSuite() { delete dir_; }
  static dq::testing::TempDir* dir_;
  static json replay(const std::vector<std::string>& extra, const std::string& out) {
    std::vector<std::string> args = {"deploy", "--ckpt", (dir_->path() / "run").string(), "--replan", "8", "--out",
                                     (dir_->path() / out).string()};
    args.insert(args.end(), extra.begin(), extra.end());
    auto r = run_dq(args);
    EXPECT_EQ(r.code, 0) << r.err;
    last_out_ = r.out;
    return json::parse(fs::read_file(dir_->path() / out / "replay_report.json"));
  }
  static std::string last_out_;
};
dq::testing::TempDir* ReplayDataset::dir_ = nullptr;
std::string ReplayDataset::last_out_;

const char* kFields[] = {"tcp_position_error_mm", "tcp_rotation_error_deg", "hand_joint_error_rad", "hand_code_accuracy"};

TEST_F(ReplayDataset, OverallIsTheActionWeightedMeanAndEpisodesMatchSingleReplays) {
  const auto d = dir_->path();
  json all = replay({"--replay", (d / "data").string()}, "all");
  ASSERT_EQ(all["episodes"].size(), 2u);
  EXPECT_EQ(all["episodes_compared"], 2);
  EXPECT_EQ(all["part"], "all");
  int64_t n = 0;
  for (const auto& e : all["episodes"]) n += e["actions_compared"].get<int64_t>();
  EXPECT_EQ(all["actions_compared"].get<int64_t>(), n);
  for (const char* f : kFields) {
    SCOPED_TRACE(f);
    ASSERT_TRUE(all.contains(f));
    double weighted = 0;
    for (const auto& e : all["episodes"]) weighted += e[f].get<double>() * e["actions_compared"].get<double>();
    EXPECT_NEAR(all[f].get<double>(), weighted / n, 1e-9);
  }
  // The two episodes differ, so the plain mean of the episode means is not the answer.
  EXPECT_NE(all["episodes"][0]["actions_compared"], all["episodes"][1]["actions_compared"]);
  // The table: a row per episode and the mean.
  EXPECT_NE(last_out_.find("ep_000000"), std::string::npos) << last_out_;
  EXPECT_NE(last_out_.find("ep_000001"), std::string::npos) << last_out_;
  EXPECT_NE(last_out_.find("mean (2 eps)"), std::string::npos) << last_out_;
  // Each episode's numbers are those of replaying it alone (same seed per episode).
  for (int i = 0; i < 2; ++i) {
    const std::string name = all["episodes"][i]["episode"];
    json one = replay({"--replay", (d / "data" / name).string()}, "one_" + name);
    EXPECT_EQ(one["episode"], (d / "data" / name).string());
    EXPECT_EQ(one["actions_compared"], all["episodes"][i]["actions_compared"]);
    for (const char* f : kFields) EXPECT_NEAR(one[f].get<double>(), all["episodes"][i][f].get<double>(), 1e-9) << f;
    EXPECT_FALSE(one.contains("episodes"));
  }
}

TEST_F(ReplayDataset, ComparesWithWhatTheRunWasTrainedToPredict) {
  const auto d = dir_->path();
  const std::string ep = (d / "data" / "ep_000000").string();
  json cmd = replay({"--replay", ep}, "src_command");
  EXPECT_EQ(cmd["action_source"], "command");
  // The same weights, declared as trained on the reached poses (action_source: state): the
  // targets are then the TCP measured one frame later, so the errors change.
  dq::testing::copy_run(d / "run", d / "run_state");
  json rj = json::parse(fs::read_file(d / "run" / "run.json"));
  rj["action_source"] = "state";
  seal_run(&rj);  // a deliberate change, sealed again (as dq seal --reseal does)
  fs::atomic_write(d / "run_state" / "run.json", rj.dump(2));
  auto r = run_dq({"deploy", "--ckpt", (d / "run_state").string(), "--replan", "8", "--replay", ep, "--out",
                   (d / "src_state").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  json st = json::parse(fs::read_file(d / "src_state" / "replay_report.json"));
  EXPECT_EQ(st["action_source"], "state");
  EXPECT_EQ(st["actions_compared"], cmd["actions_compared"]);
  EXPECT_NE(st["tcp_position_error_mm"].get<double>(), cmd["tcp_position_error_mm"].get<double>());
}

TEST_F(ReplayDataset, SplitPartSelectsItsEpisodes) {
  const auto d = dir_->path();
  const json split = json::parse(fs::read_file(d / "data" / "splits" / "half.json"));
  for (const char* part : {"train", "val"}) {
    json rep = replay({"--replay", (d / "data").string(), "--split", "half", "--part", part}, std::string("part_") + part);
    ASSERT_EQ(rep["episodes"].size(), split[part].size());
    EXPECT_EQ(rep["episodes"][0]["episode"], split[part][0]);
    EXPECT_EQ(rep["part"], part);
    EXPECT_EQ(rep["split"], "half");
    EXPECT_EQ(rep["actions_compared"], rep["episodes"][0]["actions_compared"]);
  }
}

TEST_F(ReplayDataset, BadSelectionsAreOneLineErrors) {
  const auto d = dir_->path();
  const std::string run = (d / "run").string();
  auto one_line = [](const std::string& s) { return std::count(s.begin(), s.end(), '\n') == 1; };
  // --part on a single episode, a bad part, --split without --part: usage errors (2).
  for (const auto& extra : std::vector<std::vector<std::string>>{
           {"--replay", (d / "data" / "ep_000000").string(), "--part", "val"},
           {"--replay", (d / "data").string(), "--split", "half", "--part", "test"},
           {"--replay", (d / "data").string(), "--split", "half"}}) {
    std::vector<std::string> args = {"deploy", "--ckpt", run};
    args.insert(args.end(), extra.begin(), extra.end());
    auto r = run_dq(args);
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_TRUE(one_line(r.err)) << r.err;
  }
  // A split that does not exist: a runtime error naming its file.
  auto r = run_dq({"deploy", "--ckpt", run, "--replay", (d / "data").string(), "--split", "nope", "--part", "val"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("splits/nope.json"), std::string::npos) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
  // Neither an episode nor a dataset.
  dq::testing::TempDir empty;
  r = run_dq({"deploy", "--ckpt", run, "--replay", empty.path().string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find(empty.path().string()), std::string::npos) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
}

// Code labels written by another quantizer number other hand states: the replay says so and
// does not score them (it used to report a meaningless accuracy).
TEST_F(ReplayDataset, LabelsOfAnotherQuantizerAreNotScored) {
  const auto d = dir_->path();
  stdfs::copy(d / "data", d / "data_other", stdfs::copy_options::recursive);
  for (const auto& args : std::vector<std::vector<std::string>>{
           {"quantize", (d / "data_other").string(), "-o", (d / "quant_other").string(), "--epochs", "40", "--seed", "7",
            "--kmeans-restarts", "1"},
           {"reindex", (d / "data_other").string(), "-q", (d / "quant_other").string()}}) {
    auto r = run_dq(args);
    ASSERT_EQ(r.code, 0) << r.err;
  }
  auto r = run_dq({"deploy", "--ckpt", (d / "run").string(), "--replan", "8", "--replay", (d / "data_other").string(),
                   "--out", (d / "other").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("another quantizer"), std::string::npos) << r.err;
  json j = json::parse(fs::read_file(d / "other" / "replay_report.json"));
  EXPECT_FALSE(j.contains("hand_code_accuracy")) << j.dump(2);
  EXPECT_GT(j["actions_compared"].get<int64_t>(), 0);
  // The run's own labels are scored.
  json own = replay({"--replay", (d / "data").string()}, "own");
  EXPECT_TRUE(own.contains("hand_code_accuracy"));
}

}  // namespace
}  // namespace dq
