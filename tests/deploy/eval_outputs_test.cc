// dq eval's per-trial outputs: --record (one dataset per policy, an episode per trial with the
// executed hand codes), --video (a video and a plot per trial, linked from results.md for the
// failed trials), and the plot's parts on their own (demonstrations found from a checkpoint
// folder, objects and paths drawn).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/fs.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "data_formats/validate.h"
#include "deploy/protocol.h"
#include "deploy/trial_plot.h"
#include "exports/video.h"
#include "tests/deploy/tiny_run.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::run_dq;
using nlohmann::json;

class EvalOutputs : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new dq::testing::TempDir("dq-eval-outputs");
    std::string err;
    ASSERT_TRUE(dq::testing::make_tiny_run(dir_->path(), &err)) << err;
  }
  static void TearDownTestSuite() { delete dir_; }
  static dq::testing::TempDir* dir_;
};
dq::testing::TempDir* EvalOutputs::dir_ = nullptr;

// Number of pixels of exactly this BGR colour.
int count_color(const cv::Mat& img, cv::Vec3b c) {
  int n = 0;
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) n += img.at<cv::Vec3b>(y, x) == c;
  return n;
}

TEST_F(EvalOutputs, RecordAndVideoPerTrial) {
  const auto d = dir_->path();
  // Two policies (the run and its checkpoint folder), so each gets its own dataset.
  fs::atomic_write(d / "proto.yaml", "task: pick_place\ntrials: 2\nseed_start: 700\nphases: [grasp, place]\nmax_steps: 7\n"
                                     "policies:\n  - {name: tiny, ckpt: " + (d / "run").string() + "}\n"
                                     "  - {name: tiny ck, ckpt: " + (d / "run" / "checkpoints" / "epoch_0000").string() +
                                     ", replan_every: 2}\n");
  const auto out = d / "eval", rec = d / "rollouts";
  auto r = run_dq({"eval", (d / "proto.yaml").string(), "--out", out.string(), "--record", rec.string(), "--video"});
  ASSERT_EQ(r.code, 0) << r.err;
  auto p = deploy::load_protocol((d / "proto.yaml").string());
  auto trials = deploy::read_trials(out, p);
  ASSERT_EQ(trials.size(), 4u);
  const std::string md = fs::read_file(out / "results.md");
  for (const auto& t : trials) {
    SCOPED_TRACE(t.policy + " trial " + std::to_string(t.trial));
    // The episode: one frame per trial step, the executed codes, who/what/which seed in meta.
    ASSERT_TRUE(t.extra.contains("episode"));
    const stdfs::path ep_dir = t.extra["episode"].get<std::string>();
    EXPECT_EQ(ep_dir.parent_path(), rec / t.policy);
    auto v = episode::validate(ep_dir);
    EXPECT_TRUE(v.clean()) << (v.problems.empty() ? "" : v.problems[0].what);
    auto ep = episode::Episode::open(ep_dir);
    EXPECT_EQ(ep.num_frames(), t.steps);
    EXPECT_EQ(t.steps, 7);
    ASSERT_TRUE(episode::has_derived(ep, "executed_code"));
    auto codes = npy::to_doubles(npy::parse(episode::read_derived(ep, "executed_code"), "executed_code"), "executed_code");
    EXPECT_EQ(static_cast<int64_t>(codes.size()), t.steps);
    EXPECT_GE(*std::max_element(codes.begin(), codes.end()), 0.0);  // a code scheme: codes were executed
    EXPECT_EQ(ep.meta().extra["policy"]["name"], t.policy);
    EXPECT_EQ(ep.meta().extra["eval"]["trial"], t.trial);
    EXPECT_EQ(ep.meta().extra["eval"]["seed"], t.seed);
    EXPECT_NE(ep.meta().extra["policy"]["ckpt"].get<std::string>().find("run"), std::string::npos);
    EXPECT_TRUE(ep.meta().extra.contains("layout"));
    // Video and plot next to each other under OUT/videos/<policy>/, paths relative to OUT.
    ASSERT_TRUE(t.extra.contains("video"));
    ASSERT_TRUE(t.extra.contains("plot"));
    const std::string video = t.extra["video"], plot = t.extra["plot"];
    EXPECT_EQ(stdfs::path(video).parent_path(), stdfs::path("videos") / t.policy);
    EXPECT_TRUE(stdfs::exists(out / video)) << video;
    EXPECT_GT(stdfs::file_size(out / video), 0u);
    const auto mp4 = exports::probe_mp4(out / video);  // H.264 that browsers play, one frame per tick
    EXPECT_EQ(mp4.codec, "avc1");
    EXPECT_EQ(mp4.pix_fmt, "yuv420p");
    EXPECT_EQ(mp4.frames, t.steps);
    cv::Mat img = cv::imread((out / plot).string());
    ASSERT_FALSE(img.empty()) << plot;
    EXPECT_GT(img.rows, 500);
    // Every trial failed (7 steps): results.md links its video (spaces percent-encoded).
    std::string link = video;
    for (size_t i; (i = link.find(' ')) != std::string::npos;) link.replace(i, 1, "%20");
    EXPECT_NE(md.find("(" + link + ")"), std::string::npos) << md;
  }
  // One dataset per policy, indexed.
  for (const auto& name : {"tiny", "tiny ck"}) {
    EXPECT_TRUE(stdfs::exists(rec / name / "index.json"));
    EXPECT_TRUE(stdfs::exists(rec / name / "provenance.json"));
    EXPECT_EQ(episode::Dataset::open(rec / name).episodes().size(), 2u);
  }
  EXPECT_NE(md.find("## Failed trials"), std::string::npos);
  EXPECT_NE(md.find("[episode](../rollouts/tiny/ep_000001)"), std::string::npos) << md;
}

TEST_F(EvalOutputs, DemonstrationsFoundFromRunOrCheckpoint) {
  const auto d = dir_->path();
  for (const auto& ck : {d / "run", d / "run" / "checkpoints" / "epoch_0000"}) {
    auto demos = deploy::load_demonstrations(ck.string());
    ASSERT_EQ(demos.tcp_xy.size(), 2u) << demos.note;
    auto ep = episode::Episode::open(d / "data" / "ep_000001");
    ASSERT_EQ(static_cast<int64_t>(demos.tcp_xy[1].size()), ep.num_frames());
    EXPECT_EQ(demos.tcp_xy[1][5][0], ep.frame(5).tcp[0]);
    EXPECT_EQ(demos.tcp_xy[1][5][1], ep.frame(5).tcp[1]);
  }
  // The dataset moved away: no demonstrations, a note, no exception.
  dq::testing::TempDir elsewhere;
  fs::atomic_write(elsewhere / "train_config.json", R"({"data": "/nonexistent/data", "train_episodes": ["ep_000000"]})");
  auto none = deploy::load_demonstrations(elsewhere.path().string());
  EXPECT_TRUE(none.tcp_xy.empty());
  EXPECT_NE(none.note.find("not found"), std::string::npos) << none.note;
  EXPECT_TRUE(deploy::load_demonstrations((elsewhere / "nothing").string()).tcp_xy.empty());
}

TEST_F(EvalOutputs, PlotDrawsPathObjectsAndCodes) {
  dq::testing::TempDir tmp;
  deploy::TrialPlot p;
  p.title = "test";
  for (int i = 0; i < 50; ++i) p.executed.push_back({0.4 + 0.004 * i, -0.1 + 0.004 * i});
  const auto path = tmp / "plot.png";
  deploy::save_trial_plot(path, p);
  cv::Mat bare = cv::imread(path.string());
  ASSERT_FALSE(bare.empty());
  const cv::Vec3b exec(200, 80, 20), object(20, 120, 220), code(150, 60, 150);
  EXPECT_GT(count_color(bare, exec), 200);   // the executed path
  EXPECT_LT(count_color(bare, object), 50);  // only the legend (nothing placed)
  EXPECT_EQ(count_color(bare, code), 0);     // no codes: no step plot
  p.layout = json::parse(R"({"toy": {"xy": [0.45, -0.05], "size": [0.04, 0.04, 0.04]},
                             "bin": {"xy": [0.55, 0.1], "inner_half_width": 0.06}, "open_angle_rad": 1.0})");
  p.demos.push_back({{0.3, 0.0}, {0.35, 0.05}});
  p.codes.assign(50, 3);
  p.num_codes = 8;
  deploy::save_trial_plot(path, p);
  cv::Mat full = cv::imread(path.string());
  EXPECT_GT(count_color(full, object), count_color(bare, object) + 300);  // toy disc and bin square
  EXPECT_GT(count_color(full, code), 300);
}

}  // namespace
}  // namespace dq
