// `dq view` itself (in-process, tests/testing/run_dq.h): it prints the URL, serves until its time is
// up and stops; a folder it cannot show is a one-line error naming it (exit 1). And the views of
// folders real commands wrote: a tiny trained run (tests/deploy/tiny_run.h) and `dq eval --video`
// of it (2 trials of 7 steps) — the evaluation's table, trials with their H.264 videos and plots
// (played in headless Chromium), the run's checkpoints and that evaluation found for it, the
// re-indexed dataset's hand codes.
#include <gtest/gtest.h>

#include <algorithm>
#include <thread>

#include "tests/deploy/tiny_run.h"
#include "tests/view/view_browser.h"

namespace dq::view {
namespace {

using nlohmann::json;
using testing::run_dq;
using test::open_in_browser;

TEST(ViewCommand, PrintsTheUrlServesAndStops) {
  auto r = run_dq({"view", testing::source_path("sample_data/pick_place").string(), "--port", "0", "--seconds", "1"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("dq view: dataset"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("http://127.0.0.1:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("stopped after"), std::string::npos) << r.out;
  testing::TempDir d("dq-view-cmd");
  auto bad = run_dq({"view", (d / "nothing").string()});
  EXPECT_EQ(bad.code, 1);
  EXPECT_EQ(bad.err, "dq view: error: " + (d / "nothing").string() + ": not a folder\n");
  auto empty = run_dq({"view", d.path().string()});
  EXPECT_EQ(empty.code, 1);
  EXPECT_EQ(std::count(empty.err.begin(), empty.err.end(), '\n'), 1) << empty.err;
  EXPECT_NE(empty.err.find(d.path().string()), std::string::npos) << empty.err;
  EXPECT_EQ(run_dq({"view"}).code, 2);
  auto help = run_dq({"view", "--help"});
  EXPECT_EQ(help.code, 0);
  EXPECT_NE(help.out.find("--host-name"), std::string::npos);
}

TEST(ViewCommand, ShowsWhatRealCommandsWrote) {
  testing::TempDir dir("dq-view-real");
  const auto d = dir.path();
  std::string err;
  ASSERT_TRUE(testing::make_tiny_run(d, &err)) << err;
  fs::atomic_write(d / "proto.yaml", "task: pick_place\ntrials: 2\nseed_start: 700\nphases: [grasp, place]\nmax_steps: 7\n"
                                     "policies:\n  - {name: tiny, ckpt: " + (d / "run").string() + "}\n");
  auto r = run_dq({"eval", (d / "proto.yaml").string(), "--out", (d / "eval").string(), "--video"});
  ASSERT_EQ(r.code, 0) << r.err;

  const Site eval_site(d / "eval");
  const json ev = json::parse(eval_site.get("/api/eval").body);
  ASSERT_EQ(ev["trials"].size(), 2u);
  for (const auto& t : ev["trials"]) {
    EXPECT_TRUE(t["video"].is_string()) << t.dump();
    EXPECT_TRUE(t["plot"].is_string()) << t.dump();
  }
  EXPECT_EQ(ev["table"]["rows"][0]["policy"], "tiny");
  const json run = json::parse(Site(d / "run").get("/api/run").body);
  EXPECT_FALSE(run["checkpoints"].empty());
  ASSERT_EQ(run["evaluations"].size(), 1u);  // ../eval names the run
  EXPECT_EQ(run["evaluations"][0]["checkpoint"], "run");
  const json ep = json::parse(Site(d / "data").get("/api/episode/0").body);
  EXPECT_TRUE(ep["hand_code"].is_array());  // dq reindex wrote derived/hand_code
  EXPECT_EQ(ep["hand_code"].size(), ep["t"].size());

  auto o = open_in_browser(d / "eval", "real-eval");
  ASSERT_TRUE(o);
  EXPECT_EQ(o->eval("document.querySelectorAll('#trials .trial').length"), json(2));
  EXPECT_TRUE(testing::wait_for([&] { return o->eval("[...document.querySelectorAll('#trials video')].every(v => v.readyState >= 1)") == json(true); }, 20.0));
  EXPECT_TRUE(testing::wait_for([&] { return o->eval("[...document.querySelectorAll('#trials img')].every(i => i.complete && i.naturalWidth > 0)") == json(true); }, 20.0));
  auto p = open_in_browser(d / "run", "real-run");
  ASSERT_TRUE(p);
  EXPECT_EQ(p->eval("document.querySelectorAll('#evaluations tr.evaluation').length"), json(1));
  EXPECT_EQ(p->eval("document.querySelectorAll('#checkpoints tr.checkpoint').length"), json(run["checkpoints"].size()));
  auto q = open_in_browser(d / "data", "real-data");
  ASSERT_TRUE(q);
  EXPECT_GT(q->colours("plot-code"), 5);
  EXPECT_GT(q->colours("cloud"), 20);
}

}  // namespace
}  // namespace dq::view
