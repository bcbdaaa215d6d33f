// dq seal on a copy of the shipped policy made to look like an older run (its run_sha256 taken
// out): dq export (and deploy, eval: the same loader) refuse it in one line naming run.json and
// the command; dq seal makes it loadable and records what it did; sealing again changes nothing;
// a run.json changed afterwards is refused by both until dq seal --reseal.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "core/run_seal.h"
#include "deploy/policy_runner.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using nlohmann::json;
using testing::run_dq;

size_t lines(const std::string& s) { return static_cast<size_t>(std::count(s.begin(), s.end(), '\n')); }

TEST(Seal, SealingAnOldRunMakesItLoadableAndAChangedOneIsRefused) {
  testing::TempDir tmp("dq-seal");
  const stdfs::path run = tmp / "old";
  stdfs::copy(testing::source_path("sample_data/policies/pick_place_dqrise"), run, stdfs::copy_options::recursive);
  stdfs::remove(run / "seal_provenance.json");
  json rj = json::parse(fs::read_file(run / "run.json"));
  ASSERT_TRUE(run_seal_ok(rj)) << "the shipped policy is not sealed";
  rj.erase("run_sha256");  // as dq wrote runs before it sealed them
  fs::atomic_write(run / "run.json", rj.dump(2));
  auto r = run_dq({"export", run.string(), "-o", (tmp / "x").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find((run / "run.json").string() + ": not sealed"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("dq seal " + run.string()), std::string::npos) << r.err;
  EXPECT_EQ(lines(r.err), 1u) << r.err;
  r = run_dq({"seal", run.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find((run / "run.json").string() + ": sealed"), std::string::npos) << r.out;
  EXPECT_NO_THROW(deploy::PolicyRunner(run.string()));
  const json prov = json::parse(fs::read_file(run / "seal_provenance.json"));
  EXPECT_EQ(prov["argv"][1], "seal");
  EXPECT_EQ(prov["inputs"][0]["role"], "run.json");
  // Again: nothing to do.
  const std::string sealed = fs::read_file(run / "run.json");
  r = run_dq({"seal", run.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("already sealed"), std::string::npos) << r.out;
  EXPECT_EQ(fs::read_file(run / "run.json"), sealed);
  // A normalisation bound tripled after sealing: refused by export and by seal, until --reseal.
  json t = json::parse(sealed);
  t["normalization"]["xyz_max"][2] = 3 * t["normalization"]["xyz_max"][2].get<double>();
  fs::atomic_write(run / "run.json", t.dump(2));
  r = run_dq({"export", run.string(), "-o", (tmp / "x").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find((run / "run.json").string() + ": changed since it was sealed"), std::string::npos) << r.err;
  EXPECT_EQ(lines(r.err), 1u) << r.err;
  r = run_dq({"seal", run.string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--reseal"), std::string::npos) << r.err;
  EXPECT_EQ(lines(r.err), 1u) << r.err;
  r = run_dq({"seal", "--reseal", run.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NO_THROW(deploy::PolicyRunner(run.string()));
  EXPECT_EQ(run_dq({"seal", "--help"}).code, 0);
}

}  // namespace
}  // namespace dq
