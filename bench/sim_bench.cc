// Simulator figures: physics step rate, control step (IK + servo substeps), camera render
// time per frame (EGL offscreen and mj_ray), a whole scripted episode without images.
// Run: ./build/bench/dq_bench_sim   (figures are reported, never asserted)
#include <benchmark/benchmark.h>

#include "core/rng.h"
#include "sim/cell.h"
#include "sim/episode_runner.h"
#include "sim/task.h"

namespace {
using namespace dq::sim;

std::unique_ptr<Cell> make_cell(int w, int h, bool egl) {
  auto task = make_task("pick_place");
  dq::Rng rng(0, 1);
  SceneSpec s = task->build(rng);
  CellOptions o;
  o.cameras = default_cameras(w, h, false);
  o.allow_egl = egl;
  return std::make_unique<Cell>(s, o);
}

void BM_PhysicsStep(benchmark::State& st) {
  auto c = make_cell(64, 48, true);
  for (auto _ : st) c->step_physics(1);
  st.counters["steps/s"] = benchmark::Counter(static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
  st.counters["sim_x_realtime"] = benchmark::Counter(st.iterations() * c->model()->opt.timestep, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_PhysicsStep)->UseRealTime();

void BM_ControlStep(benchmark::State& st) {
  auto c = make_cell(64, 48, true);
  Pose p = c->tcp();
  double s = 0;
  for (auto _ : st) {
    Pose t = p;
    t.p.y() += 0.1 * std::sin(s += 0.05);
    c->command_tcp(t);
    c->step();
  }
  st.counters["substeps"] = c->substeps();
}
BENCHMARK(BM_ControlStep)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_RenderEgl(benchmark::State& st) {
  auto c = make_cell(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)), true);
  c->render();  // create the context
  for (auto _ : st) benchmark::DoNotOptimize(c->render());
  // Time per camera frame = reported time / 2 (two cameras per iteration).
  st.counters["camera_frames/s"] = benchmark::Counter(2.0 * st.iterations(), benchmark::Counter::kIsRate);
  st.SetLabel(c->renderer()->backend() == RenderBackend::kEgl ? "egl, 2 cameras rgb+depth" : "raycast fallback");
}
BENCHMARK(BM_RenderEgl)->Args({640, 480})->Args({320, 240})->Args({160, 120})->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RenderRaycast(benchmark::State& st) {
  auto c = make_cell(static_cast<int>(st.range(0)), static_cast<int>(st.range(1)), false);
  for (auto _ : st) benchmark::DoNotOptimize(c->render());
  st.counters["camera_frames/s"] = benchmark::Counter(2.0 * st.iterations(), benchmark::Counter::kIsRate);
  st.SetLabel("mj_ray, 2 cameras rgb+depth");
}
BENCHMARK(BM_RenderRaycast)->Args({320, 240})->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ScriptedEpisodeNoImages(benchmark::State& st) {
  uint64_t seed = 0;
  for (auto _ : st) {
    EpisodeConfig cfg;
    cfg.seed = seed++;
    cfg.render = false;
    EpisodeRunner r(cfg);
    auto res = r.run(nullptr);
    benchmark::DoNotOptimize(res.frames);
  }
}
BENCHMARK(BM_ScriptedEpisodeNoImages)->Unit(benchmark::kMillisecond)->Iterations(5)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
