// The control loop after warm-up allocates nothing on its thread (issue 6), and the inference
// modes' stop paths: the watchdog (sync and async) and Ctrl-C / SIGTERM with the inference
// thread joined.
//
// Counting (tests/testing/count_allocs.h): this binary replaces the global operator new /
// delete (every form) and interposes the malloc family, so C++ containers, Eigen, OpenCV and
// MuJoCo allocations are all counted. Counting is per thread: the test thread runs run_loop(), so
// it is the control thread; every other thread (the inference thread, the watchdog, the
// policy's worker pool) is counted separately. LoopConfig::on_tick opens the counting window
// at the start of tick N and closes it at the start of tick M.
//
// Which thread allocates what (printed by the tests): in async mode the control thread makes
// 0 allocations in ticks N..M-1; the sim backend's camera thread allocates inside the GL
// driver (EGL rendering); the inference thread allocates in every policy call
// (policy::Policy::predict builds tensors; its one-cloud batch vector is copied in
// PolicyRunner::predict_cloud). In sync mode the control thread allocates only on replan ticks,
// inside the policy call.
#include <gtest/gtest.h>


#include <array>
#include <atomic>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <thread>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "data_formats/validate.h"
#include "deploy/control_loop.h"
#include "core/error.h"
#include "hw/backend.h"
#include "tests/testing/count_allocs.h"
#include "tests/testing/testing.h"

using namespace dq::testing::allocs;

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::run_dq;

// A tiny raw-joint policy trained on two scripted demonstrations (as tests/deploy/rollout).
class ControlLoop : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new dq::testing::TempDir("dq-alloc");
    const auto d = dir_->path();
    auto r = run_dq({"collect", "--task", "pick_place", "--episodes", "2", "--resolution", "64x48", "--out", (d / "data").string()});
    ASSERT_EQ(r.code, 0) << r.err;
    r = run_dq({"train", "--data", (d / "data").string(), "--hand", "raw", "--out", (d / "run").string(), "--epochs", "1",
                "--batch-size", "8", "--set", "data.voxel_size=0.02", "--set", "data.horizon=8", "--set",
                "augment.enabled=false", "--set", "data.val_fraction=0", "--set", "policy.encoder.init_dim=8", "--set",
                "policy.encoder.planes=[8, 16]", "--set", "policy.encoder.out_channels=32", "--set",
                "policy.transformer.d_model=32", "--set", "policy.transformer.heads=4", "--set",
                "policy.transformer.encoder_layers=1", "--set", "policy.transformer.dim_feedforward=64", "--set",
                "policy.unet.down_dims=[32]", "--set", "policy.unet.n_groups=4", "--set", "policy.unet.step_embed_dim=16",
                "--set", "policy.diffusion.num_inference_steps=4"});
    ASSERT_EQ(r.code, 0) << r.err;
  }
  static void TearDownTestSuite() { delete dir_; }
  void SetUp() override {
    t_control = true;
    g_window = false;
    g_control = 0;
    g_other = 0;
    g_traces = 0;
    deploy::reset_stop_request();
  }
  static std::unique_ptr<hw::Backend> backend(bool realtime, double hz = 50) {
    hw::SimBackendOptions so;
    so.task = "pick_place";
    so.seed = 5;
    so.width = 64;
    so.height = 48;
    so.control_hz = hz;
    // EGL where it works (else ray casting): the sim backend renders on its camera thread, so
    // the GL driver's allocations (Mesa allocates in every render) are not the control thread's.
    so.allow_egl = true;
    so.realtime = realtime;
    return hw::make_sim_backend(so);
  }
  static deploy::PolicyRunner runner() { return deploy::PolicyRunner((dir_->path() / "run").string()); }
  static dq::testing::TempDir* dir_;
};
dq::testing::TempDir* ControlLoop::dir_ = nullptr;

// The counter is real: allocations of every kind on this thread inside the window are seen.
TEST_F(ControlLoop, CounterSeesEveryKindOfAllocation) {
  g_traces = 3;  // no backtraces for the deliberate ones
  g_window = true;
  auto* i = new int(3);
  void* m = std::malloc(100);
  Eigen::VectorXd v(1000);
  cv::Mat img(48, 64, CV_8UC3);
  std::vector<double> w(10);
  g_window = false;
  EXPECT_GE(g_control.load(), 5);
  delete i;
  std::free(m);
  g_control = 0;
  g_window = true;
  std::thread([] { std::vector<int> x(100); }).join();
  g_window = false;
  EXPECT_GE(g_other.load(), 1);
}

constexpr int kWarmup = 10, kTicks = 60;

TEST_F(ControlLoop, AsyncControlThreadAllocatesNothingAfterWarmup) {
  auto b = backend(/*realtime=*/true);
  auto r = runner();
  deploy::LoopConfig cfg;
  cfg.inference = deploy::InferenceMode::kAsync;
  cfg.replan_every = 2;
  cfg.max_steps = kTicks;
  cfg.stop_when_task_over = false;
  cfg.on_tick = [](int t) {
    if (t == kWarmup) g_window = true;
    if (t == kTicks - 1) g_window = false;  // ticks kWarmup .. kTicks-2 counted in full
  };
  g_traces = 0;
  auto rep = deploy::run_loop(*b, r, cfg);
  g_window = false;
  EXPECT_EQ(rep.steps, kTicks) << rep.stop_reason();
  EXPECT_EQ(rep.inference_mode, deploy::InferenceMode::kAsync);
  EXPECT_GT(rep.replans, 3) << "the inference thread delivered chunks";
  EXPECT_EQ(g_control.load(), 0) << "control-thread allocations in ticks " << kWarmup << ".." << kTicks - 2
                                  << " (backtraces of the first ones on stderr)";
  EXPECT_GT(g_other.load(), 0) << "the policy calls (inference thread) allocate, so the window saw them";
  std::printf("async, ticks %d..%d: control thread %ld allocations; other threads (inference, policy pool) %ld; "
              "%d chunks, delay median %.0f max %.0f ticks, %d stale\n",
              kWarmup, kTicks - 2, g_control.load(), g_other.load(), rep.replans, rep.delay_ticks.median_ms,
              rep.delay_ticks.max_ms, rep.stale_chunks);
}

// Recording too: the control thread copies each frame into the recorder's ring; PNG encoding
// happens on the recorder's thread. The episode comes out complete and valid.
TEST_F(ControlLoop, AsyncWithRecorderControlThreadAllocatesNothing) {
  auto b = backend(/*realtime=*/true);
  auto r = runner();
  const auto ep = dir_->path() / "rec" / "ep_000000";
  stdfs::create_directories(ep.parent_path());
  episode::Writer w(ep, b->describe());
  deploy::LoopConfig cfg;
  cfg.inference = deploy::InferenceMode::kAsync;
  cfg.replan_every = 2;
  cfg.max_steps = kTicks;
  cfg.stop_when_task_over = false;
  cfg.on_tick = [](int t) {
    if (t == kWarmup) g_window = true;
    if (t == kTicks - 1) g_window = false;
  };
  auto rep = deploy::run_loop(*b, r, cfg, &w);
  g_window = false;
  EXPECT_EQ(g_control.load(), 0) << "control-thread allocations with the recorder (backtraces on stderr)";
  EXPECT_EQ(w.frames_written(), kTicks) << "every tick recorded before run_loop returned";
  episode::Annotations a;
  a.outcome = "unknown";
  w.close(a);
  EXPECT_TRUE(episode::validate(ep).clean());
  std::printf("async + recorder: control thread %ld allocations in ticks %d..%d; %d waits for a recorder slot\n",
              g_control.load(), kWarmup, kTicks - 2, rep.recorder_waits);
}

// Sync mode: only replan ticks allocate, and only inside the policy call.
TEST_F(ControlLoop, SyncAllocatesOnlyInPolicyCalls) {
  auto b = backend(/*realtime=*/false);
  auto r = runner();
  static std::array<long, kTicks + 1> at_start{};
  deploy::LoopConfig cfg;
  cfg.inference = deploy::InferenceMode::kSync;
  cfg.replan_every = 3;
  cfg.max_steps = kTicks;
  cfg.stop_when_task_over = false;
  cfg.on_tick = [](int t) {
    if (t == kWarmup) g_window = true;
    at_start[static_cast<size_t>(t)] = g_control.load();
  };
  g_traces = 3;  // policy calls allocate by design: no backtraces
  auto rep = deploy::run_loop(*b, r, cfg);
  g_window = false;
  at_start[kTicks] = g_control.load();
  ASSERT_EQ(rep.steps, kTicks);
  long in_policy = 0;
  for (int t = kWarmup; t < kTicks - 1; ++t) {  // the last tick's count includes the report's
    long n = at_start[t + 1] - at_start[t];
    if (t % cfg.replan_every == 0)
      in_policy += n;
    else
      EXPECT_EQ(n, 0) << "tick " << t << " (no policy call) allocated";
  }
  EXPECT_GT(in_policy, 0);
  std::printf("sync: %ld control-thread allocations in the policy calls of ticks %d..%d, 0 elsewhere\n", in_policy,
              kWarmup, kTicks - 2);
}

TEST_F(ControlLoop, SyncWatchdogStopsTheArmWhenInferenceStalls) {
  auto b = backend(false);
  auto r = runner();
  deploy::LoopConfig cfg;
  cfg.inference = deploy::InferenceMode::kSync;
  cfg.max_steps = 40;
  cfg.watchdog_s = 0.2;
  cfg.stop_when_task_over = false;
  static int calls;
  calls = 0;
  cfg.before_inference = [] {
    if (++calls == 2) std::this_thread::sleep_for(std::chrono::milliseconds(700));
  };
  auto rep = deploy::run_loop(*b, r, cfg);
  EXPECT_EQ(rep.stop_reason().rfind("watchdog", 0), 0u) << rep.stop_reason();
  EXPECT_TRUE(b->stopped());
  EXPECT_LT(rep.steps, 40);
}

TEST_F(ControlLoop, AsyncWatchdogStopsTheArmWhenInferenceStalls) {
  auto b = backend(true);
  auto r = runner();
  deploy::LoopConfig cfg;
  cfg.inference = deploy::InferenceMode::kAsync;
  cfg.max_steps = 200;  // 4 s at 50 Hz: the stall is noticed long before
  cfg.watchdog_s = 0.2;
  cfg.stop_when_task_over = false;
  static std::atomic<int> calls;
  calls = 0;
  cfg.before_inference = [] {
    if (++calls == 2) std::this_thread::sleep_for(std::chrono::milliseconds(900));
  };
  auto t0 = std::chrono::steady_clock::now();
  auto rep = deploy::run_loop(*b, r, cfg);
  double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(rep.stop_reason().rfind("watchdog", 0), 0u) << rep.stop_reason();
  EXPECT_TRUE(b->stopped());
  EXPECT_LT(rep.steps, 200);
  // The control thread kept ticking during the stall, which began at the second policy call
  // (posted at tick 4) — it never waits for inference ...
  EXPECT_GE(rep.steps, 6);
  // ... and run_loop returned after joining the stalled thread (the stall is 0.9 s).
  EXPECT_GE(s, 0.9);
  EXPECT_EQ(calls.load(), 2) << "no policy call after the stop";
}

TEST_F(ControlLoop, AsyncSigtermStopsSafelyAndJoinsTheInferenceThread) {
  auto b = backend(true);
  auto r = runner();
  deploy::install_signal_handlers();
  deploy::LoopConfig cfg;
  cfg.inference = deploy::InferenceMode::kAsync;
  cfg.max_steps = 200;
  cfg.stop_when_task_over = false;
  static std::atomic<int> calls;
  calls = 0;
  cfg.before_inference = [] { ++calls; };
  cfg.on_tick = [](int t) {
    if (t == 12) std::raise(SIGTERM);
  };
  auto rep = deploy::run_loop(*b, r, cfg);
  std::signal(SIGTERM, SIG_DFL);
  std::signal(SIGINT, SIG_DFL);
  deploy::reset_stop_request();
  EXPECT_EQ(rep.stop_reason(), "stop requested (signal)");
  EXPECT_EQ(rep.steps, 12);
  EXPECT_TRUE(b->stopped());
  int n = calls.load();
  EXPECT_GT(n, 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(calls.load(), n) << "the inference thread is gone";
}

// A failing policy call stops the arm and surfaces as dq::Error, in both modes (async: after
// the inference thread is joined).
TEST_F(ControlLoop, InferenceFailureStopsTheArm) {
  for (auto mode : {deploy::InferenceMode::kSync, deploy::InferenceMode::kAsync}) {
    auto b = backend(mode == deploy::InferenceMode::kAsync);
    auto r = runner();
    deploy::LoopConfig cfg;
    cfg.inference = mode;
    cfg.max_steps = 100;
    cfg.stop_when_task_over = false;
    static std::atomic<int> calls;
    calls = 0;
    cfg.before_inference = [] {
      if (++calls == 3) throw Error("injected policy failure");
    };
    try {
      deploy::run_loop(*b, r, cfg);
      ADD_FAILURE() << "run_loop returned";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("injected policy failure"), std::string::npos) << e.what();
    }
    EXPECT_TRUE(b->stopped()) << deploy::to_string(mode);
    EXPECT_EQ(calls.load(), 3) << deploy::to_string(mode);
  }
}

// A chunk delivered d ticks after its observation is used from its step d: with inference
// slowed to ~5 periods, the delays are reported and nothing stale enters the ensemble.
TEST_F(ControlLoop, AsyncReportsInferenceDelayInTicks) {
  auto b = backend(true);
  auto r = runner();
  deploy::LoopConfig cfg;
  cfg.inference = deploy::InferenceMode::kAsync;
  cfg.replan_every = 2;
  cfg.max_steps = 40;
  cfg.stop_when_task_over = false;
  cfg.before_inference = [] { std::this_thread::sleep_for(std::chrono::milliseconds(100)); };  // 5 periods at 50 Hz
  const auto t0 = std::chrono::steady_clock::now();
  auto rep = deploy::run_loop(*b, r, cfg);
  const double wall_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(rep.steps, 40);
  // The bounds follow the pace the loop really had: 20 ms ticks when the machine is idle (a
  // chunk then comes >= 5 ticks after its observation, 40 ticks hold <= 8 chunks), longer
  // ticks on a loaded machine (fewer ticks per inference, so smaller delays and more chunks).
  const double ticks_per_inference = 100.0 / (wall_ms / rep.steps);
  EXPECT_GE(rep.delay_ticks.median_ms, std::min(3.0, std::floor(ticks_per_inference) - 1))
      << "loop period " << wall_ms / rep.steps << " ms";
  if (ticks_per_inference >= 2) EXPECT_GE(rep.delay_ticks.median_ms, 1);
  EXPECT_GE(rep.replans, 2);
  // Inference is serial and each call sleeps 100 ms: at most one chunk per 100 ms of the run.
  EXPECT_LE(rep.replans, wall_ms / 100.0 + 1) << "in " << wall_ms << " ms";
  EXPECT_GT(rep.observations, rep.replans);  // observations posted while busy were replaced by newer ones
}

}  // namespace
}  // namespace dq
