// run.json's seal (core/run_seal.h), through read_sealed_run — the gate dq deploy, dq eval and
// dq export load a run through: an untouched run loads; a run.json changed after training (a
// normalisation value, the cloud crop, the weights' hash) is refused in one line naming run.json
// and the fix; a run without its seal, or sealed without the weights' hash, is refused; replaced
// weights are refused; and seal_run_folder (dq seal) makes an older, unsealed run loadable,
// refusing to bless replaced weights or, without --reseal, a changed run.json.
#include "core/run_seal.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using nlohmann::json;

// A run folder as dq wrote them before it sealed runs: run.json (what deploy reads besides the
// weights) and a weights file; with weights_sha256 if `with_weights_hash`.
json write_old_run(const stdfs::path& dir, bool with_weights_hash = true) {
  fs::make_dirs(dir);
  fs::atomic_write(dir / "policy.safetensors", std::string("not really weights, but bytes with a hash"));
  json run = {{"schema", "dq.policy_run"},
              {"hand", "code"},
              {"normalization", {{"xyz_min", {0.2, -0.4, 0.0}}, {"xyz_max", {0.8, 0.4, 0.5}}, {"num_codes", 64}}},
              {"cloud", {{"voxel_size", 0.005}, {"workspace", {{"min", {0.1, -0.5, -0.1}}, {"max", {1.0, 0.5, 0.6}}}}}},
              {"deploy", {{"ensemble", "act"}, {"replan_every", 2}}},
              {"weights", "policy.safetensors"}};
  if (with_weights_hash) run["weights_sha256"] = sha256_file((dir / "policy.safetensors").string());
  fs::atomic_write(dir / "run.json", run.dump(2));
  return run;
}

// As dq train writes it: sealed.
json write_sealed_run(const stdfs::path& dir) {
  json run = write_old_run(dir);
  seal_run(&run);
  fs::atomic_write(dir / "run.json", run.dump(2) + "\n");
  return run;
}

// The one-line refusal of read_sealed_run(dir), or "" if it loads.
std::string refusal(const stdfs::path& dir) {
  try {
    read_sealed_run(dir);
    return "";
  } catch (const Error& e) {
    return e.message();
  }
}

TEST(RunSeal, AnUntouchedRunLoadsInAnyLayout) {
  testing::TempDir tmp("runseal");
  const json run = write_sealed_run(tmp.path());
  ASSERT_EQ(run["run_sha256"].get<std::string>().size(), 64u);
  EXPECT_TRUE(run_seal_ok(run));
  EXPECT_EQ(refusal(tmp.path()), "");
  EXPECT_EQ(read_sealed_run(tmp.path()), run);
  // The seal is over the canonical content, not the bytes: re-indented, it still loads.
  fs::atomic_write(tmp / "run.json", run.dump(7));
  EXPECT_EQ(refusal(tmp.path()), "");
  fs::atomic_write(tmp / "run.json", run.dump());
  EXPECT_EQ(refusal(tmp.path()), "");
}

TEST(RunSeal, ATamperedRunJsonIsRefused) {
  testing::TempDir tmp("runseal");
  const json run = write_sealed_run(tmp.path());
  const std::string rj = (tmp / "run.json").string();
  json tripled = run;  // the normalisation's bound tripled (it loaded and clipped every tick)
  tripled["normalization"]["xyz_max"][0] = 3 * run["normalization"]["xyz_max"][0].get<double>();
  fs::atomic_write(rj, tripled.dump(2));
  const std::string why = refusal(tmp.path());
  EXPECT_EQ(why.rfind(rj + ": changed since it was sealed", 0), 0u) << why;
  EXPECT_NE(why.find("dq seal --reseal " + tmp.path().string()), std::string::npos) << why;
  EXPECT_EQ(why.find('\n'), std::string::npos) << why;
  for (const auto& edit : {json::json_pointer("/cloud/workspace/min/0"), json::json_pointer("/deploy/replan_every")}) {
    json t = run;
    t[edit] = 99;
    fs::atomic_write(rj, t.dump(2));
    EXPECT_NE(refusal(tmp.path()).find("changed since it was sealed"), std::string::npos) << edit.to_string();
  }
  json added = run;  // a key added
  added["cameras"] = json::array();
  fs::atomic_write(rj, added.dump(2));
  EXPECT_NE(refusal(tmp.path()).find("changed since it was sealed"), std::string::npos);
  json other = run;  // the weights' hash swapped for another file's
  other["weights_sha256"] = sha256_hex("other weights");
  fs::atomic_write(rj, other.dump(2));
  EXPECT_NE(refusal(tmp.path()).find("changed since it was sealed"), std::string::npos);
  json forged = run;  // a seal that is not a SHA-256 of anything
  forged["run_sha256"] = std::string(64, 'a');
  fs::atomic_write(rj, forged.dump(2));
  EXPECT_NE(refusal(tmp.path()).find("changed since it was sealed"), std::string::npos);
  fs::atomic_write(rj, run.dump(2));  // put back: loads
  EXPECT_EQ(refusal(tmp.path()), "");
  // Replaced weights (run.json untouched) are refused too, naming the weights.
  fs::atomic_write(tmp / "policy.safetensors", std::string("other bytes"));
  EXPECT_EQ(refusal(tmp.path()).rfind((tmp / "policy.safetensors").string() + ": policy weights do not match", 0), 0u);
}

TEST(RunSeal, AMissingHashIsRefused) {
  testing::TempDir tmp("runseal");
  write_old_run(tmp.path());  // weights_sha256, no run_sha256: a run from before the seal
  std::string why = refusal(tmp.path());
  EXPECT_EQ(why.rfind((tmp / "run.json").string() + ": not sealed (no run_sha256", 0), 0u) << why;
  EXPECT_NE(why.find("dq seal " + tmp.path().string()), std::string::npos) << why;
  json run = write_old_run(tmp.path(), /*with_weights_hash=*/false);
  EXPECT_NE(refusal(tmp.path()).find("not sealed"), std::string::npos);
  run["run_sha256"] = run_seal(run);  // sealed content without the weights' hash: not enough
  fs::atomic_write(tmp / "run.json", run.dump(2));
  why = refusal(tmp.path());
  EXPECT_NE(why.find("no weights_sha256"), std::string::npos) << why;
  EXPECT_THROW(seal_run(&run), Error);  // nor is one made so
  EXPECT_FALSE(run_seal_ok(json::object()));
}

TEST(RunSeal, SealingAnOldRunMakesItLoadable) {
  testing::TempDir tmp("runseal");
  write_old_run(tmp.path(), /*with_weights_hash=*/false);
  ASSERT_NE(refusal(tmp.path()), "");
  const std::string before = sha256_file((tmp / "run.json").string());
  SealRecord r = seal_run_folder(tmp.path(), /*reseal=*/false);
  EXPECT_TRUE(r.sealed);
  EXPECT_EQ(r.old_sha256, before);
  EXPECT_EQ(r.weights_sha256, sha256_file((tmp / "policy.safetensors").string()));
  EXPECT_EQ(refusal(tmp.path()), "");
  const json sealed = read_sealed_run(tmp.path());
  EXPECT_EQ(sealed["run_sha256"], r.run_sha256);
  EXPECT_EQ(sealed["normalization"]["xyz_max"][0], 0.8);  // the content is kept
  // Sealed again: nothing to do, nothing changed.
  const std::string text = fs::read_file(tmp / "run.json");
  EXPECT_FALSE(seal_run_folder(tmp.path(), false).sealed);
  EXPECT_EQ(fs::read_file(tmp / "run.json"), text);
  // A change after sealing is not re-sealed by accident; with reseal (deliberate) it is.
  json changed = sealed;
  changed["deploy"]["replan_every"] = 4;
  fs::atomic_write(tmp / "run.json", changed.dump(2));
  try {
    seal_run_folder(tmp.path(), false);
    ADD_FAILURE() << "a changed run.json was sealed without --reseal";
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("--reseal"), std::string::npos) << e.message();
  }
  EXPECT_TRUE(seal_run_folder(tmp.path(), true).sealed);
  EXPECT_EQ(read_sealed_run(tmp.path())["deploy"]["replan_every"], 4);
  // Weights that differ from the recorded hash are never sealed in.
  fs::atomic_write(tmp / "policy.safetensors", std::string("replaced"));
  EXPECT_THROW(seal_run_folder(tmp.path(), true), Error);
  EXPECT_NE(refusal(tmp.path()), "");
}

// The policy scripts/demo.sh and the rig tests use is sealed (re-sealed when seals came in:
// sample_data/policies/pick_place_dqrise/README.md) and its weights match.
TEST(RunSeal, TheShippedPolicyIsSealed) {
  const stdfs::path run = testing::source_path("sample_data/policies/pick_place_dqrise");
  EXPECT_EQ(refusal(run), "");
}

}  // namespace
}  // namespace dq
