// Control-loop figures (issue 6): tick latency median / p99 / max, missed deadlines, cloud and
// inference latency, inference delay in ticks, and allocations per tick after warm-up on the
// control thread and on the others — for sync and async inference, on the simulated cell.
//
// Needs a trained run (e.g. the `small` config):
//   DQ_BENCH_DEPLOY_RUN=out/run_small ./build/bench/dq_bench_deploy
// Optional: DQ_BENCH_DEPLOY_STEPS (ticks per run, default 150), DQ_BENCH_DEPLOY_RES (WxH,
// default 320x240), DQ_BENCH_DEPLOY_EGL=0 (ray-cast cameras), DQ_BENCH_DEPLOY_EXTRA_MS=N (sleep N ms
// before every policy call: emulates a slower policy or a loaded machine, labelled as such),
// DQ_BENCH_DEPLOY_TRACE=1 (backtraces of the first control-thread allocations). One iteration = one episode of
// that many ticks at 10 Hz, re-planning every 4 ticks; with pacing ("realtime") an episode takes
// steps / 10 seconds of wall time. Figures are reported, never asserted.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdlib>
#include <string>
#include <thread>

#include "deploy/control_loop.h"
#include "hw/backend.h"
#include "tests/testing/count_allocs.h"

namespace {
using namespace dq;
namespace al = dq::testing::allocs;

constexpr int kWarmup = 10;

int env_int(const char* k, int dflt) {
  const char* v = std::getenv(k);
  return v && *v ? std::atoi(v) : dflt;
}

// Args: inference (0 sync, 1 async), realtime pacing (0 / 1).
void BM_ControlLoop(benchmark::State& st) {
  const char* run = std::getenv("DQ_BENCH_DEPLOY_RUN");
  if (!run || !*run) {
    st.SkipWithError("set DQ_BENCH_DEPLOY_RUN to a dq train run folder (e.g. the small config)");
    return;
  }
  const bool async = st.range(0) == 1, realtime = st.range(1) == 1;
  const int steps = env_int("DQ_BENCH_DEPLOY_STEPS", 150);
  int w = 320, h = 240;
  if (const char* r = std::getenv("DQ_BENCH_DEPLOY_RES")) std::sscanf(r, "%dx%d", &w, &h);
  deploy::PolicyRunner runner(run);
  al::t_control = true;
  static int window_end;
  window_end = steps - 1;
  deploy::LoopReport rep;
  long control = 0, other = 0;
  uint64_t seed = 0;
  for (auto _ : st) {
    hw::SimBackendOptions so;
    so.task = "pick_place";
    so.seed = seed++;
    so.width = w;
    so.height = h;
    so.allow_egl = env_int("DQ_BENCH_DEPLOY_EGL", 1) != 0;
    so.realtime = realtime;
    auto backend = hw::make_sim_backend(so);
    deploy::LoopConfig cfg;
    cfg.inference = async ? deploy::InferenceMode::kAsync : deploy::InferenceMode::kSync;
    cfg.max_steps = steps;
    cfg.stop_when_task_over = false;
    cfg.seed = so.seed;
    cfg.on_tick = [](int t) {
      if (t == kWarmup) al::g_window = true;
      if (t == window_end) al::g_window = false;
    };
    static int extra_ms;
    extra_ms = env_int("DQ_BENCH_DEPLOY_EXTRA_MS", 0);
    if (extra_ms > 0)
      cfg.before_inference = [] { std::this_thread::sleep_for(std::chrono::milliseconds(extra_ms)); };
    al::g_control = 0;
    al::g_other = 0;
    al::g_traces = env_int("DQ_BENCH_DEPLOY_TRACE", 0) ? 0 : 3;  // backtraces of the first 3 control-thread allocations
    rep = deploy::run_loop(*backend, runner, cfg);
    al::g_window = false;
    control += al::g_control.load();
    other += al::g_other.load();
  }
  const double counted = static_cast<double>(st.iterations()) * (steps - 1 - kWarmup);
  st.counters["tick_med_ms"] = rep.tick.median_ms;
  st.counters["tick_p99_ms"] = rep.tick.p99_ms;
  st.counters["tick_max_ms"] = rep.tick.max_ms;
  st.counters["missed"] = rep.missed_deadlines;
  st.counters["ticks"] = rep.steps;
  st.counters["cloud_med_ms"] = rep.cloud.median_ms;
  st.counters["inf_med_ms"] = rep.inference.median_ms;
  st.counters["inf_p99_ms"] = rep.inference.p99_ms;
  st.counters["chunks"] = rep.replans;
  st.counters["delay_med_ticks"] = rep.delay_ticks.median_ms;
  st.counters["delay_max_ticks"] = rep.delay_ticks.max_ms;
  st.counters["stale"] = rep.stale_chunks;
  st.counters["ctl_allocs_per_tick"] = control / counted;
  st.counters["other_allocs_per_tick"] = other / counted;
  st.SetLabel(std::string(async ? "async" : "sync") + (realtime ? ", realtime" : ", free-running") + ", " +
              std::to_string(w) + "x" + std::to_string(h) +
              (env_int("DQ_BENCH_DEPLOY_EGL", 1) ? "" : ", ray-cast") +
              (env_int("DQ_BENCH_DEPLOY_EXTRA_MS", 0) ? ", +" + std::to_string(env_int("DQ_BENCH_DEPLOY_EXTRA_MS", 0)) +
                                                             " ms injected per policy call"
                                                       : ""));
}
// sync free-running = dq eval's mode; sync and async with pacing = a robot's clock.
BENCHMARK(BM_ControlLoop)
    ->ArgNames({"async", "realtime"})
    ->Args({0, 0})
    ->Args({0, 1})
    ->Args({1, 1})
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
