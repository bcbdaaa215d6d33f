// dq view's page in a real browser: headless Chromium (tests/testing/browser.h) opens the three
// views — sample_data's dataset (and a copy with a derived hand code, for its plot), an evaluation
// folder laid out as dq eval --video writes it (results.csv, trial files, an H.264 video and a plot
// per trial), and runs (the shipped policy; a run with checkpoints and an evaluation of one) — and
// the test checks that no error reached the console (script errors, failed loads, refused content),
// that the canvases (plots, the WebGL cloud, the success chart, the loss curves) are drawn, not
// blank, that the screenshot is not blank, and that the tables hold as many rows as the folder has
// episodes, policies, trials and checkpoints. Env DQ_VIEW_SHOTS=DIR keeps the screenshots there.
// (tests/view/command_test.cc: the same on the folders a real dq eval writes, and `dq view`.)
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "tests/view/view_browser.h"

namespace dq::view {
namespace {

using nlohmann::json;
using test::open_in_browser;

const stdfs::path kSample = testing::source_path("sample_data/pick_place");
const stdfs::path kShipped = testing::source_path("sample_data/policies/pick_place_dqrise");

// An evaluation folder as dq eval --video lays it out: two policies, three trials of the first
// (two failed), one of the second, each with an H.264 video and a top-view plot.
void write_eval(const stdfs::path& d, const stdfs::path& run) {
  fs::make_dirs(d / "trials" / "A");
  fs::make_dirs(d / "trials" / "B");
  fs::make_dirs(d / "videos" / "A");
  fs::make_dirs(d / "videos" / "B");
  fs::atomic_write(d / "results.csv",
                   "policy,phase,successes,trials,rate,ci_low,ci_high\n"
                   "A,grasp,2,3,0.666667,0.207655,0.938510\nA,place,1,3,0.333333,0.061490,0.792345\nA,average,,,0.500000,,\n"
                   "B,grasp,1,1,1.000000,0.206549,1.000000\nB,place,1,1,1.000000,0.206549,1.000000\nB,average,,,1.000000,,\n");
  fs::atomic_write(d / "results.md", "# pick_place: 3 trials per policy\n");
  const std::vector<std::tuple<std::string, int, bool, bool>> trials = {
      {"A", 0, true, false}, {"A", 1, false, false}, {"A", 2, true, true}, {"B", 0, true, true}};
  for (const auto& [pol, k, grasp, place] : trials) {
    const std::string base = fmt::format("videos/{}/trial_{:03d}", pol, k);
    cv::VideoWriter vw((d / (base + ".mp4")).string(), cv::VideoWriter::fourcc('a', 'v', 'c', '1'), 10, cv::Size(64, 48));
    ASSERT_TRUE(vw.isOpened()) << "OpenCV cannot write H.264";
    for (int f = 0; f < 10; ++f) {
      cv::Mat frame(48, 64, CV_8UC3, cv::Scalar(40, 80 + 10 * f, 120));
      cv::circle(frame, {6 * f, 24}, 5, cv::Scalar(0, 255, 0), -1);
      vw.write(frame);
    }
    vw.release();
    cv::Mat plot(120, 160, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::line(plot, {10, 100}, {150, 20}, cv::Scalar(200, 80, 30), 2);
    cv::imwrite((d / (base + "_plot.png")).string(), plot);
    json t = {{"policy", pol}, {"trial", k}, {"seed", 700 + k}, {"steps", 10},
              {"phases", {{{"phase", "grasp"}, {"success", grasp}}, {{"phase", "place"}, {"success", place}}}},
              {"extra", {{"stop_reason", place ? "task over" : "max steps"}, {"video", base + ".mp4"}, {"plot", base + "_plot.png"}}}};
    fs::atomic_write(d / "trials" / pol / fmt::format("trial_{:03d}.json", k), t.dump(2));
  }
  fs::atomic_write(d / "provenance.json",
                   json{{"cwd", run.parent_path().string()},
                        {"inputs", {{{"role", "checkpoint"}, {"name", "A"}, {"path", (run / "checkpoints" / "epoch_0001").string()}}}}}
                       .dump());
}

// A run folder as dq train writes it: loss over 6 epochs, the configuration, two checkpoints.
void write_run(const stdfs::path& d) {
  fs::make_dirs(d / "checkpoints" / "epoch_0000");
  fs::make_dirs(d / "checkpoints" / "epoch_0001");
  std::string loss = "epoch,step,lr,loss,arm,hand,val\n";
  for (int e = 0; e < 6; ++e)
    loss += fmt::format("{},{},{},{},{},{},{}\n", e, 10 * (e + 1), 0.001 * (1 - e / 6.0), 0.5 / (e + 1), 0.4 / (e + 1),
                        0.1 / (e + 1), 0.6 / (e + 1));
  fs::atomic_write(d / "loss.csv", loss);
  fs::atomic_write(d / "run.json", R"({"hand": "code", "horizon": 8, "cameras": []})");
  fs::atomic_write(d / "train_config.json", R"({"config": {"train": {"epochs": 6, "batch_size": 8}}})");
  for (const char* ck : {"epoch_0000", "epoch_0001"}) {
    fs::atomic_write(d / "checkpoints" / ck / "deploy.safetensors", std::string(2000, 'w'));
    fs::atomic_write(d / "checkpoints" / ck / "run.json", "{}");
  }
}

TEST(ViewPage, DatasetShowsEpisodesCamerasPlotsAndTheCloud) {
  auto o = open_in_browser(kSample, "view-dataset");
  ASSERT_TRUE(o);
  EXPECT_EQ(o->eval("document.querySelectorAll('#episodes tr.episode').length"), json(6));
  EXPECT_EQ(o->eval("document.querySelectorAll('.cams img').length"), json(4));  // 2 cameras x colour, depth
  EXPECT_TRUE(testing::wait_for([&] {
    return o->eval("[...document.querySelectorAll('.cams img')].every(i => i.complete && i.naturalWidth === +i.getAttribute('width'))") == json(true);
  }, 20.0));
  EXPECT_GT(o->colours("plot-tcp"), 5);
  EXPECT_GT(o->colours("plot-hand"), 5);
  EXPECT_EQ(o->eval("!!document.getElementById('plot-code')"), json(false));  // not re-indexed
  EXPECT_EQ(o->eval("document.querySelectorAll('.chip').length"), json(2));  // grasp, place
  EXPECT_GT(o->colours("cloud"), 50) << "the WebGL cloud is blank";
  // Scrubbing moves the frame: the cloud of another frame is fetched and drawn.
  o->eval("(() => { const s = document.getElementById('scrub'); s.value = 120; s.dispatchEvent(new Event('input')); })()");
  EXPECT_TRUE(testing::wait_for([&] { return o->eval("document.getElementById('cloud-info').textContent.startsWith('frame 120:')") == json(true); }, 20.0));
  // Another episode.
  o->eval("document.querySelectorAll('#episodes tr.episode')[3].click()");
  EXPECT_TRUE(testing::wait_for([&] { return o->eval("document.querySelector('#episode h2').textContent.startsWith('ep_000003')") == json(true); }, 20.0));
  EXPECT_EQ(o->eval("JSON.stringify(window.__errors)"), json("[]"));
}

TEST(ViewPage, AnEpisodeWithAHandCodeHasItsPlot) {
  testing::TempDir d("dq-view-code");
  fs::make_dirs(d / "data" / "ep_000002");
  stdfs::copy(kSample / "ep_000002", d / "data" / "ep_000002", stdfs::copy_options::recursive);
  const auto ep = episode::Episode::open(d / "data" / "ep_000002");
  std::vector<float> code(ep.num_frames());
  for (size_t i = 0; i < code.size(); ++i) code[i] = -1.0f + 2.0f * i / code.size();
  episode::write_derived(ep, "hand_code", npy::serialize(npy::from_floats(code, {ep.num_frames()})), json{{"producer", "test"}});
  auto o = open_in_browser(d / "data", "hand-code");
  ASSERT_TRUE(o);
  EXPECT_EQ(o->eval("document.querySelectorAll('#episodes tr.episode').length"), json(1));
  EXPECT_GT(o->colours("plot-code"), 5);
}

TEST(ViewPage, EvaluationShowsTheTableAndEveryTrialFailuresFirst) {
  testing::TempDir d("dq-view-evalpage");
  write_eval(d / "eval", d / "run");
  auto o = open_in_browser(d / "eval", "view-eval");
  ASSERT_TRUE(o);
  EXPECT_EQ(o->eval("document.querySelectorAll('#results tr.result').length"), json(2));  // two policies
  EXPECT_EQ(o->eval("document.querySelectorAll('#results th').length"), json(4));  // Policy, grasp, place, Avg.
  EXPECT_EQ(o->eval("document.querySelectorAll('#trials .trial').length"), json(4));
  EXPECT_EQ(o->eval("[...document.querySelectorAll('#trials .trial')].map(c => c.classList.contains('failed')).join()"),
            json("true,true,false,false"));  // failures first
  EXPECT_EQ(o->eval("document.querySelectorAll('#trials video').length"), json(4));
  EXPECT_GT(o->colours("rates"), 3);
  // The H.264 video loads in the browser (its metadata at least), the plots too.
  EXPECT_TRUE(testing::wait_for([&] { return o->eval("[...document.querySelectorAll('#trials video')].every(v => v.readyState >= 1)") == json(true); }, 20.0));
  EXPECT_TRUE(testing::wait_for([&] { return o->eval("[...document.querySelectorAll('#trials img')].every(i => i.complete && i.naturalWidth === 160)") == json(true); }, 20.0));
  EXPECT_EQ(o->eval("document.querySelector('#trials video').duration > 0.5"), json(true));
  EXPECT_EQ(o->eval("JSON.stringify(window.__errors)"), json("[]"));
}

TEST(ViewPage, RunShowsLossCheckpointsAndTheirEvaluations) {
  testing::TempDir d("dq-view-runpage");
  write_run(d / "run");
  write_eval(d / "evals" / "epoch1", d / "run");
  auto o = open_in_browser(d / "run", "run-with-checkpoints");
  ASSERT_TRUE(o);
  EXPECT_EQ(o->eval("document.querySelectorAll('#checkpoints tr.checkpoint').length"), json(2));
  EXPECT_EQ(o->eval("document.querySelectorAll('#evaluations tr.evaluation').length"), json(1));
  EXPECT_NE(o->eval("document.querySelectorAll('#checkpoints tr.checkpoint')[1].textContent").get<std::string>().find("evals/epoch1"),
            std::string::npos);
  EXPECT_GT(o->colours("loss"), 3);
  EXPECT_NE(o->eval("document.getElementById('config').textContent").get<std::string>().find("\"batch_size\": 8"), std::string::npos);
  // The shipped policy (an export: 40 epochs of loss, no checkpoints).
  auto s = open_in_browser(kShipped, "view-run");
  ASSERT_TRUE(s);
  EXPECT_GT(s->colours("loss"), 10);
  EXPECT_EQ(s->eval("document.querySelectorAll('#checkpoints tr').length"), json(0));
  EXPECT_EQ(s->eval("document.querySelector('main').textContent.includes('over 40 epochs')"), json(true));
}

}  // namespace
}  // namespace dq::view
