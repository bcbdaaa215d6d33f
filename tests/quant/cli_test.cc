// dq quantize and dq reindex end to end, in-process: a dataset whose hand states come from
// a known mixture, the output folders, derived labels, and refusal of bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "core/rng.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "quant/reindex.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {
namespace stdfs = std::filesystem;
using testing::run_dq;

// 16 hand poses; every episode visits them with small noise. Actions = next state.
Eigen::MatrixXd poses() {
  Rng rng(21);
  Eigen::MatrixXd c(16, 6);
  for (int k = 0; k < 16; ++k)
    for (int j = 0; j < 6; ++j) c(k, j) = rng.uniform(0.0, 1.4);
  return c;
}

void write_dataset(const stdfs::path& dir, int episodes, int frames) {
  Eigen::MatrixXd c = poses();
  Rng rng(5);
  for (int e = 0; e < episodes; ++e) {
    episode::Meta m;
    m.task = e % 2 ? "open_jar" : "pick_place";
    m.source = "sim";
    episode::Writer w(dir / fmt::format("ep_{:06d}", e), m);
    for (int i = 0; i < frames; ++i) {
      episode::Frame f;
      f.t = 0.1 * i;
      f.joints.assign(7, 0.0);
      int k = (i / 5 + e) % 16;
      for (int j = 0; j < 6; ++j) {
        f.hand[j] = c(k, j) + 0.01 * rng.normal();
        f.action_hand[j] = c(k, j) + 0.01 * rng.normal();
      }
      w.append(f);
    }
    episode::Annotations a;
    a.outcome = "success";
    w.close(a);
  }
  episode::Dataset::write_index(dir);
}

nlohmann::json read_json(const stdfs::path& p) { return nlohmann::json::parse(fs::read_file(p)); }

TEST(QuantizeCli, DatasetToQuantizerToReindexedLabels) {
  testing::TempDir tmp("dq-quant-cli");
  stdfs::path ds = tmp / "ds", q = tmp / "quant";
  write_dataset(ds, 4, 120);
  auto r = run_dq({"quantize", ds.string(), "-o", q.string(), "--epochs", "40", "--lr", "3e-3", "--seed", "1"});
  ASSERT_EQ(r.code, 0) << r.err;
  for (auto f : {"model.safetensors", "model.json", "codebook.npy", "codebook.json", "codes.npy",
                 "codes_episodes.json", "report.json", "report.txt", "report.png", "provenance.json"})
    EXPECT_TRUE(stdfs::exists(q / f)) << f;
  auto rep = read_json(q / "report.json");
  EXPECT_EQ(rep["frames"], 480);
  EXPECT_EQ(rep["num_states"], 16);
  EXPECT_EQ(rep["codes_used"], 16);
  // 16 well separated poses: the codes reach the k-means bound (noise level).
  EXPECT_LT(rep["recon_mse"].get<double>(), 2.0 * rep["kmeans_bound_mse"].get<double>() + 1e-4);
  auto codes = npy::load((q / "codes.npy").string());
  EXPECT_EQ(codes.shape, (std::vector<int64_t>{480}));
  auto cb = npy::load((q / "codebook.npy").string());
  EXPECT_EQ(cb.shape, (std::vector<int64_t>{16, 6}));
  auto meta = read_json(q / "model.json");
  EXPECT_EQ(meta["config"]["layers"], 2);
  EXPECT_EQ(meta["normalization"]["mean"].size(), 6u);
  EXPECT_EQ(read_json(q / "provenance.json")["inputs"][0]["role"], "hand_states");
  // Refuses to overwrite without --force.
  EXPECT_EQ(run_dq({"quantize", ds.string(), "-o", q.string(), "--epochs", "1"}).code, 1);

  // reindex: labels for every frame, ordered along PC1.
  r = run_dq({"reindex", ds.string(), "-q", q.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  auto rj = read_json(q / "reindex.json");
  EXPECT_EQ(rj["order"], "pc1");
  ASSERT_EQ(rj["codes"].size(), 16u);
  for (int i = 0; i + 1 < 16; ++i) EXPECT_LE(rj["codes"][i]["pc1"].get<double>(), rj["codes"][i + 1]["pc1"].get<double>());
  EXPECT_LE(rj["mean_neighbour_distance"]["pc1_order"].get<double>(), rj["mean_neighbour_distance"]["vq_order"].get<double>());
  EXPECT_TRUE(stdfs::exists(q / "reindex.png"));
  EXPECT_TRUE(stdfs::exists(q / "reindex_report.txt"));
  auto ds_open = episode::Dataset::open(ds);
  quant::HandCodebook hc = quant::HandCodebook::load(q.string());
  for (size_t e = 0; e < ds_open.episodes().size(); ++e) {
    auto ep = ds_open.episode(e);
    auto idx = npy::parse(episode::read_derived(ep, "hand_index"), "hand_index");
    auto sc = npy::parse(episode::read_derived(ep, "hand_code"), "hand_code");
    ASSERT_EQ(idx.shape, (std::vector<int64_t>{ep.num_frames()}));
    auto iv = npy::to_doubles(idx, "i"), sv = npy::to_doubles(sc, "s");
    Eigen::MatrixXd act = ep.hand_actions();
    for (int64_t i = 0; i < ep.num_frames(); ++i) {
      ASSERT_GE(iv[i], 0);
      ASSERT_LT(iv[i], 16);
      EXPECT_NEAR(sv[i], -1.0 + 2.0 * iv[i] / 15, 1e-6);
      // The run-time helper maps the scaled label back to a hand state near the action.
      EXPECT_LT((hc.hand_state_for(sv[i]) - act.row(i).transpose()).norm(), 0.2);
    }
    auto dj = read_json(ep.dir() / "derived" / "hand_index.json");
    EXPECT_EQ(dj["provenance"]["num_states"], 16);
    EXPECT_EQ(dj["provenance"]["quantizer_model_sha256"], rj["quantizer_model_sha256"]);
  }
  // Ablation order.
  ASSERT_EQ(run_dq({"reindex", ds.string(), "-q", q.string(), "--order", "vq"}).code, 0);
  rj = read_json(q / "reindex.json");
  for (int i = 0; i < 16; ++i) EXPECT_EQ(rj["codes"][i]["code"], i);
  EXPECT_EQ(run_dq({"reindex", ds.string(), "-q", q.string(), "--order", "sideways"}).code, 2);
  // Task filter.
  stdfs::path q2 = tmp / "quant2";
  r = run_dq({"quantize", ds.string(), "-o", q2.string(), "--epochs", "2", "--task", "open_jar"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(read_json(q2 / "report.json")["frames"], 240);
  EXPECT_EQ(run_dq({"quantize", ds.string(), "-o", (tmp / "q3").string(), "--task", "nope"}).code, 1);
}

TEST(QuantizeCli, RefusesBadInput) {
  testing::TempDir tmp("dq-quant-bad");
  auto write = [&](const std::string& name, const std::string& text) {
    fs::atomic_write(tmp / name, text);
    return (tmp / name).string();
  };
  auto expect_error = [&](const std::vector<std::string>& args, const std::string& needle, int code = 1) {
    auto r = run_dq(args);
    EXPECT_EQ(r.code, code) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << "stderr: " << r.err;
  };
  std::string out = (tmp / "q").string();
  expect_error({"quantize", write("empty.csv", ""), "-o", out}, "empty input");
  expect_error({"quantize", write("header.csv", "a,b,c,d,e,f\n"), "-o", out}, "empty input");
  expect_error({"quantize", write("nan.csv", "0,0,0,0,0,0\n0,nan,0,0,0,0\n"), "-o", out}, "hand state 1 joint 1 is nan");
  expect_error({"quantize", write("inf.csv", "0,0,0,0,0,inf\n"), "-o", out}, "is inf");
  expect_error({"quantize", write("five.csv", "0,0,0,0,0\n1,1,1,1,1\n"), "-o", out}, "have 5 columns, expected 6");
  expect_error({"quantize", write("ragged.csv", "0,0,0,0,0,0\n1,1,1\n"), "-o", out}, "3 values, expected 6");
  std::string same;
  for (int i = 0; i < 100; ++i) same += fmt::format("{},0,0,0,0,0\n", i % 3);
  expect_error({"quantize", write("few.csv", same), "-o", out}, "only 3 distinct hand states for K = 16");
  npy::save((tmp / "flat.npy").string(), npy::from_doubles(std::vector<double>(12, 1.0), {12}));
  expect_error({"quantize", (tmp / "flat.npy").string(), "-o", out}, "got 1 dimension");
  expect_error({"quantize", (tmp / "missing.npy").string(), "-o", out}, "no such file");
  expect_error({"quantize", write("x.txt2", "1"), "-o", out}, "unknown input kind");
  expect_error({"quantize", write("ok.csv", "0,0,0,0,0,0\n"), "-o", out, "--codes", "0"}, "--codes", 2);
  expect_error({"quantize", write("ok2.csv", "0,0,0,0,0,0\n"), "-o", out, "--lr", "0"}, "--lr", 2);
  // Accepts any D with --dim 0 and a header row; fewer codes for a small input.
  std::string csv = "a,b\n";
  for (int i = 0; i < 40; ++i) csv += fmt::format("{},{}\n", i % 4, (i / 4) % 2);
  auto r = run_dq({"quantize", write("two.csv", csv), "-o", out, "--dim", "0", "--layers", "1", "--codes", "4", "--epochs", "3"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(read_json(stdfs::path(out) / "model.json")["joint_names"], (nlohmann::json{"a", "b"}));
}

TEST(QuantizeCli, HelpHasDescriptionAndExample) {
  for (std::string cmd : {"quantize", "reindex"}) {
    auto r = run_dq({cmd, "--help"});
    EXPECT_EQ(r.code, 0);
    EXPECT_NE(r.out.find("Example"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("dq " + cmd + " "), std::string::npos) << r.out;
  }
}

}  // namespace
}  // namespace dq
