// dq deploy / dq eval options: --inference-steps and the protocol's inference_steps reach the
// policy; the cameras default to the policy's training resolution and differences from the
// training cameras are warned about; the report carries the cloud sizes the policy saw.
#include <gtest/gtest.h>

#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/rng.h"
#include "core/run_seal.h"
#include "data_formats/episode.h"
#include "deploy/camera_check.h"
#include "deploy/policy_runner.h"
#include "deploy/protocol.h"
#include "tests/deploy/tiny_run.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::run_dq;
using nlohmann::json;

class DeployOptions : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new dq::testing::TempDir("dq-deploy-options");
    std::string err;
    ASSERT_TRUE(dq::testing::make_tiny_run(dir_->path(), &err)) << err;
  }
  static void TearDownTestSuite() { delete dir_; }
  static dq::testing::TempDir* dir_;
  static std::string run() { return (dir_->path() / "run").string(); }
  // A sim rollout of `steps` sync ticks; returns the deploy report (and the result in *r).
  static json deploy(const std::string& ckpt, const std::string& out, std::vector<std::string> extra,
                     dq::testing::CliResult* r, int steps = 4) {
    std::vector<std::string> args = {"deploy", "--backend", "sim", "--task", "pick_place", "--ckpt", ckpt, "--seed", "5",
                                     "--steps", std::to_string(steps), "--inference", "sync", "--out",
                                     (dir_->path() / out).string()};
    args.insert(args.end(), extra.begin(), extra.end());
    *r = run_dq(args);
    EXPECT_EQ(r->code, 0) << r->err;
    if (r->code != 0) return json::object();
    return json::parse(fs::read_file(dir_->path() / out / "deploy_report.json"));
  }
  static size_t count(const std::string& s, const std::string& what) {
    size_t n = 0;
    for (size_t i = s.find(what); i != std::string::npos; i = s.find(what, i + 1)) ++n;
    return n;
  }
};
dq::testing::TempDir* DeployOptions::dir_ = nullptr;

// ---- inference steps ---------------------------------------------------------------------

TEST_F(DeployOptions, InferenceStepsReachThePolicy) {
  deploy::PolicyRunner runner(run());
  EXPECT_EQ(runner.inference_steps(), 4);  // the trained config's
  auto ep = episode::Episode::open(dir_->path() / "data" / "ep_000000");
  std::vector<episode::CameraFrame> frames;
  for (int c = 0; c < 2; ++c) frames.push_back(ep.images(10, c));
  auto chunk = [&](int steps) {
    runner.set_inference_steps(steps);
    Rng rng(9);
    deploy::DecodedChunk out;
    runner.predict(frames, ep.meta().cameras, rng, &out);
    for (double v : out.values) EXPECT_TRUE(std::isfinite(v));
    return out.values;
  };
  const auto a = chunk(1), b = chunk(8), c = chunk(1);
  EXPECT_NE(a, b);  // the steps change the sampling
  EXPECT_EQ(a, c);  // and nothing else does
  runner.set_inference_steps(0);
  EXPECT_EQ(runner.inference_steps(), 4);
  EXPECT_THROW(runner.set_inference_steps(1000), UsageError);

  dq::testing::CliResult r;
  json rep = deploy(run(), "steps2", {"--inference-steps", "2"}, &r);
  EXPECT_EQ(rep["inference_steps"], 2);
  rep = deploy(run(), "steps_default", {}, &r);
  EXPECT_EQ(rep["inference_steps"], 4);
  // Out of range: one line, exit 2, naming the option.
  r = run_dq({"deploy", "--backend", "sim", "--task", "pick_place", "--ckpt", run(), "--steps", "2", "--inference-steps", "1000"});
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(count(r.err, "\n"), 1u) << r.err;
  EXPECT_NE(r.err.find("--inference-steps"), std::string::npos) << r.err;
}

TEST_F(DeployOptions, ProtocolInferenceStepsPerPolicy) {
  const auto d = dir_->path();
  const std::string head = "task: pick_place\ntrials: 1\nseed_start: 40\nphases: [grasp]\nmax_steps: 3\npolicies:\n";
  fs::atomic_write(d / "steps.yaml", head + "  - {name: two, ckpt: " + run() + ", inference_steps: 2}\n  - {name: trained, ckpt: " +
                                         run() + "}\n");
  auto r = run_dq({"eval", (d / "steps.yaml").string(), "--out", (d / "eval_steps").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  auto p = deploy::load_protocol((d / "steps.yaml").string());
  auto trials = deploy::read_trials(d / "eval_steps", p);
  ASSERT_EQ(trials.size(), 2u);
  EXPECT_EQ(trials[0].extra["inference_steps"], 2);
  EXPECT_EQ(trials[1].extra["inference_steps"], 4);
  // --inference-steps overrides every policy's.
  r = run_dq({"eval", (d / "steps.yaml").string(), "--out", (d / "eval_steps3").string(), "--inference-steps", "3"});
  ASSERT_EQ(r.code, 0) << r.err;
  for (const auto& t : deploy::read_trials(d / "eval_steps3", p)) EXPECT_EQ(t.extra["inference_steps"], 3);
  // Resuming with other steps would mix them into one table: warned, naming the trial file.
  stdfs::remove(deploy::trial_path(d / "eval_steps", "trained", 0));
  r = run_dq({"eval", (d / "steps.yaml").string(), "--out", (d / "eval_steps").string(), "--inference-steps", "2"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(count(r.err, "DDIM steps at"), 0u) << r.err;  // 'two' ran with 2: nothing mixed
  stdfs::remove(deploy::trial_path(d / "eval_steps", "trained", 0));
  r = run_dq({"eval", (d / "steps.yaml").string(), "--out", (d / "eval_steps").string(), "--inference-steps", "3"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(count(r.err, "recorded with 2 DDIM steps at [64,48], this run uses 3 at 64x48"), 1u) << r.err;
  EXPECT_NE(r.err.find("trials/two/trial_000.json"), std::string::npos) << r.err;
  // Out of range for the policy: a one-line error naming the protocol, before any trial runs.
  fs::atomic_write(d / "bad_steps.yaml", head + "  - {name: many, ckpt: " + run() + ", inference_steps: 5000}\n");
  r = run_dq({"eval", (d / "bad_steps.yaml").string(), "--out", (d / "eval_bad").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(count(r.err, "\n"), 1u) << r.err;
  EXPECT_NE(r.err.find("bad_steps.yaml"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("inference_steps"), std::string::npos) << r.err;
  EXPECT_FALSE(stdfs::exists(d / "eval_bad" / "trials"));
  for (const std::string opt : {"replan_every: 9", "ensemble: newest"}) {  // the horizon is 8
    fs::atomic_write(d / "bad_opt.yaml", head + "  - {name: opt, ckpt: " + run() + ", " + opt + "}\n");
    r = run_dq({"eval", (d / "bad_opt.yaml").string(), "--out", (d / "eval_bad_opt").string()});
    EXPECT_EQ(r.code, 1) << opt;
    EXPECT_EQ(count(r.err, "\n"), 1u) << r.err;
    EXPECT_NE(r.err.find("bad_opt.yaml: policy 'opt'"), std::string::npos) << r.err;
  }
  r = run_dq({"eval", (d / "steps.yaml").string(), "--out", (d / "eval_bad2").string(), "--inference-steps", "5000"});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(count(r.err, "\n"), 1u) << r.err;
  // --video-format without --video was ignored without a word.
  r = run_dq({"eval", (d / "steps.yaml").string(), "--out", (d / "eval_bad3").string(), "--video-format", "av1"});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--video-format applies to --video"), std::string::npos) << r.err;
  EXPECT_FALSE(stdfs::exists(d / "eval_bad3" / "trials"));
  // The protocol refuses what is not a step count.
  EXPECT_THROW(deploy::parse_protocol(head + "  - {name: a, ckpt: b, inference_steps: -1}\n", "p.yaml"), Error);
  EXPECT_THROW(deploy::parse_protocol(head + "  - {name: a, ckpt: b, inference_steps: fast}\n", "p.yaml"), Error);
  EXPECT_EQ(deploy::parse_protocol(head + "  - {name: a, ckpt: b, inference_steps: 0}\n", "p.yaml").policies[0].inference_steps, 0);
}

// ---- cameras -----------------------------------------------------------------------------

TEST_F(DeployOptions, ResolutionFollowsTheTrainingCamerasAndDifferencesAreWarned) {
  const auto d = dir_->path();
  const json run_json = json::parse(fs::read_file(d / "run" / "run.json"));
  ASSERT_EQ(run_json["cameras"][0]["width"], 64);
  dq::testing::CliResult r;
  json rep = deploy(run(), "cam_default", {}, &r);
  EXPECT_EQ(rep["cameras"]["resolution"], json::array({64, 48}));
  EXPECT_EQ(rep["cameras"]["training_resolution"], true);
  EXPECT_EQ(r.err.find("cameras differ"), std::string::npos) << r.err;
  // Another resolution: one warning naming each camera and what differs.
  rep = deploy(run(), "cam_80", {"--width", "80", "--height", "60"}, &r);
  EXPECT_EQ(rep["cameras"]["resolution"], json::array({80, 60}));
  EXPECT_EQ(count(r.err, "warning: the cameras differ"), 1u) << r.err;
  EXPECT_NE(r.err.find("global_left: resolution 80x60 (trained 64x48), intrinsics K"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("global_right: resolution 80x60"), std::string::npos) << r.err;
  // The run follows its run.json: a copy that says 48x36 runs at 48x36.
  {
    dq::testing::copy_run(d / "run", d / "run48");
    json j = run_json;
    for (auto& c : j["cameras"]) c["width"] = 48, c["height"] = 36;
    seal_run(&j);  // a deliberate change, sealed again
    fs::atomic_write(d / "run48" / "run.json", j.dump(2));
    rep = deploy((d / "run48").string(), "cam_48", {}, &r);
    EXPECT_EQ(rep["cameras"]["resolution"], json::array({48, 36}));
  }
  // A camera moved by 5 mm (same resolution): the extrinsics are named, not the resolution.
  {
    dq::testing::copy_run(d / "run", d / "run_moved");
    json j = run_json;
    j["cameras"][1]["base_T_cam"][3] = j["cameras"][1]["base_T_cam"][3].get<double>() + 0.005;
    seal_run(&j);  // a deliberate change, sealed again
    fs::atomic_write(d / "run_moved" / "run.json", j.dump(2));
    rep = deploy((d / "run_moved").string(), "cam_moved", {}, &r);
    EXPECT_EQ(count(r.err, "warning: the cameras differ"), 1u) << r.err;
    EXPECT_NE(r.err.find("global_right: extrinsics base_T_cam (5.0 mm"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("global_left"), std::string::npos) << r.err;
  }
  // A run without the record: 320x240 and nothing to compare with.
  {
    dq::testing::copy_run(d / "run", d / "run_old");
    json j = run_json;
    j.erase("cameras");
    seal_run(&j);  // a deliberate change, sealed again
    fs::atomic_write(d / "run_old" / "run.json", j.dump(2));
    rep = deploy((d / "run_old").string(), "cam_old", {}, &r, 1);
    EXPECT_EQ(rep["cameras"]["resolution"], json::array({320, 240}));
    EXPECT_EQ(rep["cameras"]["training_resolution"], false);
    EXPECT_EQ(r.err.find("cameras differ"), std::string::npos) << r.err;
  }
  // eval: each policy at its own training resolution, one warning per policy at most.
  fs::atomic_write(d / "cams.yaml", "task: pick_place\ntrials: 2\nseed_start: 60\nphases: [grasp]\nmax_steps: 2\npolicies:\n"
                                    "  - {name: p64, ckpt: " + run() + "}\n  - {name: p48, ckpt: " + (d / "run48").string() +
                                    "}\n  - {name: moved, ckpt: " + (d / "run_moved").string() + "}\n");
  r = run_dq({"eval", (d / "cams.yaml").string(), "--out", (d / "eval_cams").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  auto p = deploy::load_protocol((d / "cams.yaml").string());
  for (const auto& t : deploy::read_trials(d / "eval_cams", p)) {
    const json want = t.policy == "p48" ? json::array({48, 36}) : json::array({64, 48});
    EXPECT_EQ(t.extra["cameras"]["resolution"], want) << t.policy;
    EXPECT_EQ(t.extra["cameras"]["differences"].empty(), t.policy == "p64") << t.policy;
  }
  EXPECT_EQ(count(r.err, "policy 'p64'"), 0u) << r.err;
  EXPECT_EQ(count(r.err, "policy 'moved': the cameras differ"), 1u) << r.err;  // 2 trials, 1 warning
  // --width/--height given: every policy at that resolution.
  r = run_dq({"eval", (d / "cams.yaml").string(), "--out", (d / "eval_cams80").string(), "--width", "80", "--height", "60"});
  ASSERT_EQ(r.code, 0) << r.err;
  for (const auto& t : deploy::read_trials(d / "eval_cams80", p))
    EXPECT_EQ(t.extra["cameras"]["resolution"], json::array({80, 60})) << t.policy;
}

TEST(CameraCheck, Thresholds) {
  episode::CameraInfo a;
  a.name = "cam";
  a.width = 64, a.height = 48;
  a.K = {60, 0, 31.5, 0, 60, 23.5, 0, 0, 1};
  auto b = a;
  EXPECT_TRUE(deploy::camera_differences({a}, {b}).empty());
  EXPECT_TRUE(deploy::camera_differences({}, {b}).empty());  // nothing recorded
  b.K[0] = 60 * (1 + 5e-7);                                   // below 1e-6 relative
  b.base_T_cam[3] = 0.0009;                                   // below 1 mm
  EXPECT_TRUE(deploy::camera_differences({a}, {b}).empty());
  b.K[0] = 60 * (1 + 5e-6);
  ASSERT_EQ(deploy::camera_differences({a}, {b}).size(), 1u);
  EXPECT_NE(deploy::camera_differences({a}, {b})[0].find("cam: intrinsics K"), std::string::npos);
  b = a;
  const double th = 0.15 * M_PI / 180;  // 0.15 degrees about z
  b.base_T_cam = {std::cos(th), -std::sin(th), 0, 0, std::sin(th), std::cos(th), 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  ASSERT_EQ(deploy::camera_differences({a}, {b}).size(), 1u);
  EXPECT_NE(deploy::camera_differences({a}, {b})[0].find("0.15 deg"), std::string::npos);
  b = a;
  b.name = "other";
  EXPECT_EQ(deploy::camera_differences({a}, {b}).size(), 2u);  // one missing, one unknown
  EXPECT_EQ(deploy::camera_resolution({a}).width, 64);
  EXPECT_EQ(deploy::camera_resolution({}).width, 320);
  EXPECT_EQ(deploy::camera_resolution({a}, 100, 0).width, 100);
  EXPECT_EQ(deploy::camera_resolution({a}, 100, 0).height, 48);
}

// ---- cloud sizes -------------------------------------------------------------------------

TEST_F(DeployOptions, ReportCarriesTheCloudSizesThePolicySaw) {
  const auto d = dir_->path();
  // One tick = one observation: its median and max are that cloud's size, which the recorded
  // frame rebuilds exactly (PNG colour and 16-bit depth are lossless).
  dq::testing::CliResult r;
  json rep = deploy(run(), "cloud1", {"--record", (d / "cloud_rec").string()}, &r, 1);
  ASSERT_EQ(rep["observations"], 1);
  const auto& cs = rep["cloud_sizes"];
  EXPECT_EQ(cs["points"]["median"], cs["points"]["max"]);
  deploy::PolicyRunner runner(run());
  auto ep = episode::Episode::open(d / "cloud_rec" / "ep_000000");
  std::vector<episode::CameraFrame> frames;
  for (int c = 0; c < 2; ++c) frames.push_back(ep.images(0, c));
  deploy::ObservationBuffers b;
  runner.reserve_observation(ep.meta().cameras, &b);
  deploy::StageTimes times;
  runner.build_observation(frames, ep.meta().cameras, &b, &times);
  EXPECT_GT(times.points, 0);
  EXPECT_EQ(cs["points"]["max"].get<int64_t>(), times.points);
  EXPECT_EQ(cs["voxels"]["max"].get<int64_t>(), times.voxels);
  // Several observations: median <= max, voxels <= points, at most every pixel a point.
  rep = deploy(run(), "cloud12", {"--replan", "2"}, &r, 12);
  ASSERT_EQ(rep["observations"], 6);
  const auto& c2 = rep["cloud_sizes"];
  EXPECT_GT(c2["points"]["median"].get<int64_t>(), 0);
  EXPECT_LE(c2["points"]["median"], c2["points"]["max"]);
  EXPECT_LE(c2["voxels"]["median"], c2["voxels"]["max"]);
  EXPECT_LE(c2["voxels"]["max"], c2["points"]["max"]);
  EXPECT_LE(c2["points"]["max"].get<int64_t>(), 2 * 64 * 48);
  EXPECT_NE(r.out.find(fmt::format("cloud per observation (median / max): {} / {} points", c2["points"]["median"].get<int64_t>(),
                                   c2["points"]["max"].get<int64_t>())),
            std::string::npos)
      << r.out;
}

}  // namespace
}  // namespace dq
