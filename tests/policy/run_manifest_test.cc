// The run manifest (policy/run_manifest.h): the shipped policy's run.json reads into it and writes
// back as the same JSON (so its seal still holds); unknown fields, wrong types, an unknown hand
// scheme or action target and another schema are refused naming the file; the action-target rule
// (policy/codec.h) picks the commanded pose of frame f + h or the measured pose of f + 1 + h.
#include "policy/run_manifest.h"

#include <gtest/gtest.h>

#include <functional>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/run_seal.h"
#include "tests/testing/testing.h"

namespace dq::policy {
namespace {

using nlohmann::json;

const std::string kShipped = testing::source_path("sample_data/policies/pick_place_dqrise").string();

TEST(RunManifest, TheShippedRunReadsAndWritesBackTheSameJson) {
  const json original = json::parse(fs::read_file(kShipped + "/run.json"));
  const RunManifest m = read_run_manifest(kShipped);
  EXPECT_EQ(m.hand, HandScheme::kCode);
  EXPECT_EQ(m.action_source, ActionTarget::kCommand);
  EXPECT_EQ(m.deploy.ensemble, "act");
  EXPECT_EQ(m.deploy.replan_every, 2);
  ASSERT_TRUE(m.quant_copy.has_value());
  EXPECT_EQ(*m.quant_copy, "quant");
  ASSERT_FALSE(m.cameras.empty());
  EXPECT_GT(m.normalization.num_codes, 0);
  EXPECT_EQ(to_json(m), original);  // every field, the same values: the seal over it still holds
  EXPECT_EQ(run_seal(to_json(m)), original["run_sha256"].get<std::string>());
}

TEST(RunManifest, WritingSealsItWithTheWeightsHash) {
  testing::TempDir tmp("manifest");
  RunManifest m = read_run_manifest(kShipped);
  m.task = "another task";
  write_run_manifest(tmp.path().string(), m);
  const json j = json::parse(fs::read_file((tmp / "run.json").string()));
  EXPECT_EQ(j["task"], "another task");
  EXPECT_EQ(j["run_sha256"].get<std::string>(), run_seal(j));  // sealed anew, not the old seal
  EXPECT_NE(j["run_sha256"], m.run_sha256.value());
  m.weights_sha256.reset();
  EXPECT_THROW(write_run_manifest(tmp.path().string(), m), Error);  // never without the weights' hash
}

// One line naming the file (and the field) for each kind of bad content.
TEST(RunManifest, BadContentIsRefusedNamingTheFile) {
  const json good = json::parse(fs::read_file(kShipped + "/run.json"));
  auto refused = [&](const std::function<void(json&)>& change, const std::string& says) {
    json j = good;
    change(j);
    try {
      run_manifest_from_json(j, "run/run.json");
      ADD_FAILURE() << "accepted: " << says;
    } catch (const Error& e) {
      EXPECT_EQ(e.where().rfind("run/run.json", 0), 0u) << e.where();
      EXPECT_NE((e.where() + ": " + e.what()).find(says), std::string::npos) << e.where() << ": " << e.what();
    }
  };
  refused([](json& j) { j["bogus"] = 1; }, "unknown field 'bogus'");
  refused([](json& j) { j["action_source"] = "velocity"; }, "unknown action_source 'velocity'");
  refused([](json& j) { j["hand"] = "claw"; }, "unknown hand scheme 'claw'");
  refused([](json& j) { j["hand"] = 3; }, "'hand' must be a string");
  refused([](json& j) { j["horizon"] = 2.5; }, "not a whole number");
  refused([](json& j) { j["schema"] = "something.else"; }, "is not dq.policy_run");
  refused([](json& j) { j["deploy"]["bogus"] = 0; }, "unknown field 'deploy.bogus'");
  refused([](json& j) { j["cameras"] = 4; }, "'cameras' must be a list");
  refused([](json& j) { j["normalization"].erase("xyz_min"); }, "run/run.json");
}

// An older run.json without action_source, cameras or deploy reads with their defaults.
TEST(RunManifest, MissingOptionalFieldsTakeTheirDefaults) {
  json j = json::parse(fs::read_file(kShipped + "/run.json"));
  for (const char* k : {"action_source", "cameras", "deploy", "quant_copy", "weights_dtype", "run_sha256"}) j.erase(k);
  const RunManifest m = run_manifest_from_json(j, "old/run.json");
  EXPECT_EQ(m.action_source, ActionTarget::kCommand);
  EXPECT_TRUE(m.cameras.empty());
  EXPECT_EQ(m.deploy.replan_every, DeploySettings{}.replan_every);
  EXPECT_FALSE(m.quant_copy || m.weights_dtype || m.run_sha256);
}

TEST(ActionTarget, CommandIsTheCommandOfFramePlusHStateThePoseReachedOneLater) {
  EXPECT_EQ(action_target_frame(ActionTarget::kCommand, 3, 0, 10), 3);
  EXPECT_EQ(action_target_frame(ActionTarget::kCommand, 3, 2, 10), 5);
  EXPECT_EQ(action_target_frame(ActionTarget::kState, 3, 0, 10), 4);
  EXPECT_EQ(action_target_frame(ActionTarget::kState, 3, 2, 10), 6);
  EXPECT_EQ(action_target_frame(ActionTarget::kCommand, 8, 5, 10), 9);  // clamped to the last frame
  EXPECT_EQ(action_target_frame(ActionTarget::kState, 8, 0, 10), 9);
  episode::Frame f;
  f.tcp = {1, 0, 0, 1, 0, 0, 0};
  f.action_tcp = {2, 0, 0, 1, 0, 0, 0};
  EXPECT_EQ(action_target_pose(ActionTarget::kCommand, f)[0], 2);
  EXPECT_EQ(action_target_pose(ActionTarget::kState, f)[0], 1);
  EXPECT_EQ(parse_action_target("state", "x"), ActionTarget::kState);
  EXPECT_THROW(parse_action_target("State", "x"), Error);
}

}  // namespace
}  // namespace dq::policy
