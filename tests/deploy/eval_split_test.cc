// dq eval across processes and machines (deploy/trial_split.h): a 4-trial protocol run by one
// process, by `mpirun -np 2`, and as 2 shards joined by --merge gives the same trial files and
// the same table; a resume with another split (one shard done, then 2 ranks) too.
#include <gtest/gtest.h>

#include <cstdlib>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "deploy/protocol.h"
#include "deploy/trial_split.h"
#include "tests/deploy/tiny_run.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using nlohmann::json;

TEST(TrialSplit, ShardSpecsAndShares) {
  auto s = deploy::parse_shard("2/4");
  EXPECT_EQ(s.index, 2);
  EXPECT_EQ(s.count, 4);
  for (const char* bad : {"4/4", "-1/4", "1/0", "1", "a/b", "1/4x", "/4", "1/"}) EXPECT_THROW(deploy::parse_shard(bad), UsageError) << bad;
  deploy::Protocol p;
  p.trials = 3;
  p.policies.resize(2);
  const auto all = deploy::all_trials(p);
  ASSERT_EQ(all.size(), 6u);
  EXPECT_EQ(all[4], (std::pair<int, int>{1, 1}));
  // Two shares of 4 cover every trial once.
  std::vector<int> seen(6, 0);
  for (int k = 0; k < 4; ++k)
    for (const auto& [pol, t] : deploy::take_share(all, k, 4)) ++seen[pol * 3 + t];
  for (int c : seen) EXPECT_EQ(c, 1);
  EXPECT_EQ(deploy::take_share(all, 1, 4).size(), 2u);  // positions 1, 5
}

int sh(const std::string& cmd) {
  int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::string dq(const std::string& args) { return fmt::format("DQ_THREADS=1 timeout 600 '{}' {} --quiet", DQ_BIN, args); }
std::string mpirun(int np, const std::string& args) {
  return fmt::format(
      "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl_vader_single_copy_mechanism=none "
      "DQ_THREADS=1 timeout 600 '{}' -np {} --oversubscribe '{}' {} --quiet",
      DQ_MPIEXEC, np, DQ_BIN, args);
}

// A trial file without the fields that measure time (inference latency, wall time, deadlines
// missed and recorder waits, which depend on the machine's load).
json outcome(const stdfs::path& f) {
  json j = json::parse(fs::read_file(f));
  json& e = j["extra"];
  for (auto it = e.begin(); it != e.end();) {
    const std::string k = it.key();
    if (k.find("ms") != std::string::npos || k.find("latency") != std::string::npos || k.find("seconds") != std::string::npos ||
        k.find("wall") != std::string::npos || k == "missed_deadlines" || k == "recorder_waits")
      it = e.erase(it);
    else
      ++it;
  }
  return j;
}

TEST(EvalSplit, RanksAndShardsWriteWhatOneProcessWrites) {
  dq::testing::TempDir tmp("dq-eval-split");
  const auto d = tmp.path();
  std::string err;
  ASSERT_TRUE(dq::testing::make_tiny_run(d, &err)) << err;
  const stdfs::path proto = d / "proto.yaml";
  fs::atomic_write(proto, "task: pick_place\ntrials: 4\nseed_start: 910\nphases: [grasp, place]\nmax_steps: 6\n"
                          "policies:\n  - {name: tiny, ckpt: " + (d / "run").string() + "}\n");
  const std::string P = "eval '" + proto.string() + "'";
  ASSERT_EQ(sh(dq(P + " --out '" + (d / "one").string() + "'")), 0);
  ASSERT_EQ(sh(mpirun(2, P + " --out '" + (d / "two").string() + "'")), 0);
  // Shards write their trials and no table; --merge joins them and writes it.
  ASSERT_EQ(sh(dq(P + " --out '" + (d / "s0").string() + "' --shard 0/2")), 0);
  ASSERT_EQ(sh(dq(P + " --out '" + (d / "s1").string() + "' --shard 1/2")), 0);
  EXPECT_FALSE(stdfs::exists(d / "s0" / "results.csv"));
  ASSERT_EQ(sh(dq(P + " --out '" + (d / "merged").string() + "' --merge '" + (d / "s0").string() + "' '" +
                  (d / "s1").string() + "'")),
            0);
  // Resume with another split: shard 1 of 3 first, then 2 ranks finish the rest.
  ASSERT_EQ(sh(dq(P + " --out '" + (d / "resumed").string() + "' --shard 1/3")), 0);
  ASSERT_EQ(stdfs::exists(d / "resumed" / "trials" / "tiny" / "trial_001.json"), true);
  ASSERT_EQ(sh(mpirun(2, P + " --out '" + (d / "resumed").string() + "'")), 0);

  auto p = deploy::load_protocol(proto.string());
  const std::string csv = fs::read_file(d / "one" / "results.csv");
  for (const char* dir : {"two", "merged", "resumed"}) {
    ASSERT_EQ(deploy::read_trials(d / dir, p).size(), 4u) << dir;
    for (int t = 0; t < 4; ++t)
      EXPECT_EQ(outcome(deploy::trial_path(d / dir, "tiny", t)), outcome(deploy::trial_path(d / "one", "tiny", t)))
          << dir << " trial " << t;
    EXPECT_EQ(fs::read_file(d / dir / "results.csv"), csv) << dir;
  }
  // The shards hold disjoint halves: 0 and 2, 1 and 3.
  EXPECT_TRUE(stdfs::exists(deploy::trial_path(d / "s0", "tiny", 2)));
  EXPECT_FALSE(stdfs::exists(deploy::trial_path(d / "s0", "tiny", 1)));
  // A shard whose trial disagrees with one already merged is refused, naming the file.
  json j = json::parse(fs::read_file(deploy::trial_path(d / "s1", "tiny", 1)));
  j["steps"] = j["steps"].get<int>() + 1;
  fs::atomic_write(deploy::trial_path(d / "s1", "tiny", 1), j.dump());
  EXPECT_NE(sh(dq(P + " --out '" + (d / "merged").string() + "' --merge '" + (d / "s1").string() + "' 2>/dev/null")), 0);
  EXPECT_THROW(deploy::merge_trials(d / "merged", {d / "s1"}, p), Error);
}

}  // namespace
}  // namespace dq
