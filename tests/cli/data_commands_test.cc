// dq data info/validate/recover/export/split/merge/index, run in-process.
#include <gtest/gtest.h>

#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "data_formats/validate.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::run_dq;
using dq::testing::TempDir;

class DataCommands : public ::testing::Test {
 protected:
  void SetUp() override {
    ds = tmp / "ds";
    dq::testing::write_synthetic_episode(ds / "ep_000000", 4, 2, 0, "success", "pick_place");
    dq::testing::write_synthetic_episode(ds / "ep_000001", 6, 2, 1, "failure", "pick_place");
    dq::testing::write_synthetic_episode(ds / "ep_000002", 5, 2, 2, "success", "pour");
  }
  TempDir tmp;
  stdfs::path ds;
};

TEST_F(DataCommands, InfoTableAndJson) {
  auto r = run_dq({"data", "info", ds.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("3 episodes, 15 frames"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("pick_place"), std::string::npos);
  EXPECT_NE(r.out.find("50.0"), std::string::npos) << r.out;  // pick_place success%
  auto j = run_dq({"data", "info", "--json", ds.string()});
  auto parsed = nlohmann::json::parse(j.out);
  EXPECT_EQ(parsed["frames"], 15);
  EXPECT_EQ(parsed["tasks"]["pour"]["success"], 1);
}

TEST_F(DataCommands, ValidateExitCodesAndRecover) {
  EXPECT_EQ(run_dq({"data", "validate", ds.string()}).code, episode::kValidateClean);
  stdfs::resize_file(ds / "ep_000001" / "lowdim.bin", stdfs::file_size(ds / "ep_000001" / "lowdim.bin") - 7);
  auto v = run_dq({"data", "validate", ds.string()});
  EXPECT_EQ(v.code, episode::kValidateRecoverable);
  EXPECT_NE(v.out.find("ep_000001/lowdim.bin:"), std::string::npos) << v.out;
  auto rec = run_dq({"data", "recover", ds.string()});
  EXPECT_EQ(rec.code, 0) << rec.err;
  EXPECT_NE(rec.out.find("1 lost"), std::string::npos) << rec.out;
  EXPECT_EQ(run_dq({"data", "validate", ds.string()}).code, episode::kValidateClean);
  fs::atomic_write(ds / "ep_000002" / "meta.json", "{broken", false);
  EXPECT_EQ(run_dq({"data", "validate", ds.string()}).code, episode::kValidateFatal);
  EXPECT_EQ(run_dq({"data", "recover", ds.string()}).code, episode::kValidateFatal);
}

TEST_F(DataCommands, ExportNpzAndCsv) {
  auto npz = tmp / "out.npz";
  ASSERT_EQ(run_dq({"data", "export", ds.string(), "-o", npz.string()}).code, 0);
  std::string z = fs::read_file(npz);
  // The 'hand' member is a (15, 6) float64 array equal to the episodes' hand states.
  auto pos = z.find("hand.npy");
  ASSERT_NE(pos, std::string::npos);
  auto arr = npy::parse(z.substr(pos + 8), "hand.npy");
  ASSERT_EQ(arr.shape, (std::vector<int64_t>{15, 6}));
  auto ep = episode::Episode::open(ds / "ep_000001");
  EXPECT_DOUBLE_EQ(npy::to_doubles(arr, "")[4 * 6 + 2], ep.frame(0).hand[2]);
  // 'image_age_ms' (15, 2) float32: camera 0's measured ages, camera 1's NaN (not measured).
  pos = z.find("image_age_ms.npy");
  ASSERT_NE(pos, std::string::npos);
  auto ages = npy::parse(z.substr(pos + 16), "image_age_ms.npy");
  ASSERT_EQ(ages.shape, (std::vector<int64_t>{15, 2}));
  EXPECT_EQ(ages.dtype, "<f4");
  const auto av = npy::to_doubles(ages, "");
  EXPECT_FLOAT_EQ(static_cast<float>(av[4 * 2 + 0]), ep.frame(0).image_age_ms[0]);
  EXPECT_TRUE(std::isnan(av[4 * 2 + 1]));
  auto csv = tmp / "out.csv";
  ASSERT_EQ(run_dq({"data", "export", ds.string(), "--task", "pour", "-o", csv.string()}).code, 0);
  std::string text = fs::read_file(csv);
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1 + 5);
  EXPECT_EQ(text.rfind("episode,seq,t,x,y,z,qw", 0), 0u);
  const std::string header = text.substr(0, text.find('\n')), row = text.substr(header.size() + 1, text.find('\n', header.size() + 1) - header.size() - 1);
  EXPECT_TRUE(header.ends_with(",clutch,buttons,image_age_ms_0,image_age_ms_1")) << header;
  EXPECT_TRUE(row.ends_with(fmt::format(",{:.9g},nan", 12.5))) << row;  // the first frame's ages
  EXPECT_EQ(run_dq({"data", "export", ds.string(), "--task", "nope", "-o", csv.string()}).code, 1);
}

TEST_F(DataCommands, SplitMergeIndexAndProvenance) {
  ASSERT_EQ(run_dq({"data", "split", ds.string(), "--val", "0.5", "--seed", "3"}).code, 0);
  auto d = episode::Dataset::open(ds);
  auto train = d.split("default", "train"), val = d.split("default", "val");
  EXPECT_EQ(train.size() + val.size(), 3u);
  EXPECT_GE(val.size(), 1u);  // pick_place has 2 episodes: one goes to val
  EXPECT_EQ(run_dq({"data", "split", ds.string()}).code, 1);  // exists, no --force
  EXPECT_EQ(run_dq({"data", "split", ds.string(), "--force", "--val", "1.5"}).code, 2);

  auto ds2 = tmp / "ds2";
  dq::testing::write_synthetic_episode(ds2 / "ep_000000", 3, 2, 9);
  auto merged = tmp / "merged";
  auto r = run_dq({"data", "merge", ds.string(), ds2.string(), "-o", merged.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  auto m = episode::Dataset::open(merged);
  ASSERT_EQ(m.episodes().size(), 4u);
  EXPECT_EQ(m.episodes()[3].frames, 3);
  EXPECT_TRUE(stdfs::exists(merged / "index.json"));
  auto prov = nlohmann::json::parse(fs::read_file(merged / "provenance.json"));
  EXPECT_NE(prov["command"].get<std::string>().find("data merge"), std::string::npos);
  ASSERT_EQ(prov["inputs"].size(), 2u);
  EXPECT_EQ(prov["inputs"][0]["sha256"], episode::Dataset::open(ds).fingerprint());
  EXPECT_EQ(prov["episodes"][3]["from"], (ds2 / "ep_000000").string());
  // Output that exists is refused; inputs are untouched.
  EXPECT_EQ(run_dq({"data", "merge", ds.string(), "-o", merged.string()}).code, 1);
  EXPECT_EQ(run_dq({"data", "index", ds.string()}).code, 0);
  EXPECT_TRUE(stdfs::exists(ds / "index.json"));
}

}  // namespace
}  // namespace dq
