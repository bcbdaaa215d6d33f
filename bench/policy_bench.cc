// RISE policy benchmarks on a synthetic 18,000-voxel scene at 5 mm (a 0.61 m table plane
// and three 8 cm boxes): training samples/s (forward + backward + AdamW step) for the
// `small` and `default` configs, with the achieved FLOP rate as a share of the machine's
// GEMM peak (a plain Eigen GEMM measured in the same run on all threads), and inference
// latency for one observation (encoder once + 20 DDIM steps of the UNet); and the sim recipe
// (`--config sim`) on its kind of cloud (TrainSim, InferSim).
//   ./build/bench/dq_bench_policy
//   ./build/bench/dq_bench_policy --benchmark_filter=Infer
// Figures are reported in issue notes, never asserted.
#include <benchmark/benchmark.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <memory>
#include <set>

#include <Eigen/Core>

#include "autograd/profile.h"
#include "core/parallel.h"
#include "optim/optim.h"
#include "policy/policy.h"
#include "trainers/policy_trainer.h"

namespace {

using namespace dq;
using namespace dq::policy;

// Wall and whole-process CPU time around the timed loop. The machine is shared, so next to
// the wall-clock rate we report the process CPU seconds per iteration: on dedicated cores a
// perfectly parallel run would take cpu / threads of wall time ("*_if_dedicated" counters
// are that optimistic bound; "cpu_util" = cpu / (threads · wall) shows how much of the
// cores the run actually got).
struct Clock {
  std::chrono::steady_clock::time_point w0;
  double c0;
  static double cpu() {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
  }
  Clock() : w0(std::chrono::steady_clock::now()), c0(cpu()) {}
  double wall() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count(); }
  double cpu_used() const { return cpu() - c0; }
};

// Table plane (122 x 122 voxels at z = 0) and three boxes (16 x 16 x 12 voxels, top and four
// sides), about 18,000 voxels; features xyz (metres) + rgb.
Cloud synthetic_scene(int variant) {
  std::set<std::array<int32_t, 3>> s;
  for (int x = -61; x < 61; ++x)
    for (int y = -61; y < 61; ++y) s.insert({x, y, 0});
  const int bx[3] = {-40 + variant, 5, 25}, by[3] = {-30, 20 + variant, -35};
  for (int b = 0; b < 3; ++b)
    for (int x = 0; x < 16; ++x)
      for (int y = 0; y < 16; ++y)
        for (int z = 1; z <= 12; ++z) {
          bool surface = z == 12 || x == 0 || x == 15 || y == 0 || y == 15;
          if (surface) s.insert({bx[b] + x, by[b] + y, z});
        }
  Cloud c;
  for (auto& p : s) {
    c.coords.insert(c.coords.end(), p.begin(), p.end());
    float r = p[2] > 0 ? 0.8f : -0.3f;
    c.feats.insert(c.feats.end(), {p[0] * 0.005f, p[1] * 0.005f, p[2] * 0.005f, r, -r, 0.1f});
  }
  return c;
}

// The sim recipe's input (`--config sim`, 1 cm voxels, the table cropped): a bin (16 cm,
// walls 5.5 cm), a toy (4 x 4 x 5 cm), an arm link (6 x 6 x 30 cm) and a hand (8 x 10 x 10 cm),
// surfaces only: about 1,900 voxels (a deploy observation of pick_place has a median of 1,577).
Cloud sim_scene(int variant) {
  std::set<std::array<int32_t, 3>> s;
  auto box = [&](int x0, int y0, int z0, int dx, int dy, int dz) {
    for (int x = 0; x < dx; ++x)
      for (int y = 0; y < dy; ++y)
        for (int z = 0; z < dz; ++z)
          if (x == 0 || x == dx - 1 || y == 0 || y == dy - 1 || z == 0 || z == dz - 1) s.insert({x0 + x, y0 + y, z0 + z});
  };
  box(44, 14, 0, 16, 16, 6);                  // bin
  box(48 + variant, -12, 1, 4, 4, 5);         // toy
  box(40, -3, 20, 6, 6, 30);                  // arm link
  box(44 + variant, -8, 10, 8, 10, 10);       // hand
  Cloud c;
  for (auto& p : s) {
    c.coords.insert(c.coords.end(), p.begin(), p.end());
    float r = p[2] > 5 ? 0.5f : -0.8f;
    c.feats.insert(c.feats.end(), {p[0] * 0.01f, p[1] * 0.01f, p[2] * 0.01f, r, 0.2f, -r});
  }
  return c;
}

PolicyConfig sim_config() {
  trainers::TrainOptions o;
  o.config = "sim";
  PolicyConfig c = trainers::policy_config(trainers::parse_train_config(trainers::resolve_train_config(o)), HandScheme::kCode);
  c.num_codes = 16;
  return c;
}

// Plain Eigen GEMM peak: n x n x n float, rows split over the threads (each thread one
// contiguous block of C's rows). GFLOP/s by wall clock (first) and by process CPU time per
// thread (second, the rate on dedicated cores).
struct Peak {
  double wall = 0, dedicated = 0;
};
Peak gemm_peak();
double gemm_peak_wall() { return gemm_peak().wall; }
Peak gemm_peak() {
  static Peak peak = [] {
    const int n = 1536;
    Eigen::MatrixXf a = Eigen::MatrixXf::Random(n, n), b = Eigen::MatrixXf::Random(n, n), c(n, n);
    using RM = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    RM ar = a, br = b, cr(n, n);
    auto run = [&] {
      dq::parallel_for(n, 64, [&](int64_t s, int64_t e) {
        cr.middleRows(s, e - s).noalias() = ar.middleRows(s, e - s) * br;
      });
    };
    run();
    Peak best;
    for (int rep = 0; rep < 5; ++rep) {
      Clock c;
      run();
      best.wall = std::max(best.wall, 2.0 * n * n * n / c.wall() / 1e9);
      best.dedicated = std::max(best.dedicated, 2.0 * n * n * n / (c.cpu_used() / dq::num_threads()) / 1e9);
    }
    benchmark::DoNotOptimize(cr.data());
    return best;
  }();
  return peak;
}

// Forward FLOPs of the policy for one batch (multiply-adds x 2, GEMM-like work only):
// sparse convolutions from the actual kernel maps, transformer projections / attention /
// FFN, UNet convolutions and linears for one denoiser evaluation.
double forward_flops(const PolicyConfig& c, const std::vector<Cloud>& clouds, int unet_evals_per_sample) {
  double f = 0;
  const auto& e = c.encoder;
  int64_t tokens = 0;
  for (const Cloud& cl : clouds) {
    std::vector<int32_t> co;
    for (int64_t i = 0; i < cl.size(); ++i) co.insert(co.end(), {0, cl.coords[3 * i], cl.coords[3 * i + 1], cl.coords[3 * i + 2]});
    auto s1 = std::make_shared<CoordSet>(co, 1);
    f += 2.0 * make_kernel_map(*s1, *s1, e.conv1_kernel)->pairs() * e.in_channels * e.init_dim;
    CoordSetPtr cur = downsample(*s1);  // sum pool
    int64_t in = e.init_dim;
    for (int p : e.planes) {
      CoordSetPtr nx = downsample(*cur);
      f += 2.0 * make_kernel_map(*cur, *nx, 3)->pairs() * in * p;
      f += 2.0 * make_kernel_map(*nx, *nx, 3)->pairs() * p * p;
      f += 2.0 * make_kernel_map(*cur, *nx, 1)->pairs() * in * p;
      in = p;
      cur = nx;
    }
    f += 2.0 * cur->size() * in * e.out_channels;
    tokens += std::min<int64_t>(cur->size(), e.max_tokens);
  }
  const auto& t = c.transformer;
  double d = t.d_model, L = double(tokens) / clouds.size(), B = double(clouds.size());
  double enc = 2 * L * (4 * d * d) + 2 * 2 * L * L * d + 2 * 2 * L * d * t.dim_feedforward;
  double dec = 2 * (4 * d * d) + 2 * (2 * d * d + 2 * L * d * d) + 2 * 2 * L * d + 2 * 2 * d * t.dim_feedforward;
  f += B * (t.encoder_layers * enc + t.decoder_layers * dec);
  // UNet (one evaluation per sample).
  const auto& u = c.unet;
  auto conv = [](double cin, double cout, double k, double len) { return 2 * cin * cout * k * len; };
  double cond = u.step_embed_dim + d, T = c.horizon, K = u.kernel_size;
  std::vector<double> dims = {double(c.diffusion_dim())};
  for (int v : u.down_dims) dims.push_back(v);
  double un = 2 * u.step_embed_dim * 4.0 * u.step_embed_dim * 2;
  auto res = [&](double cin, double cout, double len) {
    return conv(cin, cout, K, len) + conv(cout, cout, K, len) + 2 * cond * 2 * cout + (cin != cout ? conv(cin, cout, 1, len) : 0);
  };
  double len = T;
  size_t n = u.down_dims.size();
  for (size_t i = 0; i < n; ++i) {
    un += res(dims[i], dims[i + 1], len) + res(dims[i + 1], dims[i + 1], len);
    if (i + 1 < n) un += conv(dims[i + 1], dims[i + 1], 3, len / 2), len /= 2;
  }
  un += 2 * res(dims.back(), dims.back(), len);
  for (size_t j = 0; j + 1 < n; ++j) {
    size_t i = n - 1 - j;
    un += res(2 * dims[i + 1], dims[i], len) + res(dims[i], dims[i], len) + conv(dims[i], dims[i], 4, len);
    len *= 2;
  }
  un += conv(dims[1], dims[1], K, T) + conv(dims[1], dims[0], 1, T);
  int heads = c.hand == HandScheme::kSeparate ? 2 : 1;
  f += B * unet_evals_per_sample * heads * un;
  return f;
}

void run_train(benchmark::State& state, const PolicyConfig& cfg, bool sim = false) {
  const int B = static_cast<int>(state.range(0));
  Rng init(233);
  Policy policy(cfg, init);
  policy.train();
  Batch batch;
  batch.arm = Tensor(Shape{B, cfg.horizon, cfg.arm_dim});
  batch.hand = Tensor(Shape{B, cfg.horizon, 1});
  Rng data(1);
  for (int i = 0; i < B; ++i) batch.clouds.push_back(sim ? sim_scene(i % 4) : synthetic_scene(i % 4));
  for (int64_t i = 0; i < batch.arm.numel(); ++i) batch.arm[i] = static_cast<float>(data.uniform(-1, 1));
  for (int64_t i = 0; i < batch.hand.numel(); ++i) batch.hand[i] = static_cast<float>(data.uniform(-1, 1));
  optim::AdamW opt(policy.parameters(), 3e-4, 0.95, 0.999, 1e-8, 1e-6);
  Rng rng(2);
  auto step = [&] {
    opt.zero_grad();
    LossTerms l = policy.compute_loss(batch, rng);
    l.total.backward();
    opt.step();
    return l;
  };
  LossTerms warm = step();  // warm the buffer pool
  Peak peak = gemm_peak();
  // DQ_BENCH_PROFILE=1: per-op and per-stage times of the timed steps on stderr.
  std::unique_ptr<ag::Profile> prof;
  if (std::getenv("DQ_BENCH_PROFILE")) prof = std::make_unique<ag::Profile>();
  Clock clk;
  for (auto _ : state) {
    ag::ProfileStage st("step");
    benchmark::DoNotOptimize(step().arm);
  }
  double wall = clk.wall() / state.iterations(), cpu = clk.cpu_used() / state.iterations();
  double flops = 3 * forward_flops(cfg, batch.clouds, 1);  // forward + backward ≈ 3x forward
  int th = num_threads();
  state.counters["samples/s"] = B / wall;
  state.counters["samples/s_if_dedicated"] = B / (cpu / th);
  state.counters["cpu_util"] = cpu / (th * wall);
  state.counters["GFLOP/s"] = flops / 1e9 / wall;
  state.counters["GFLOP/s_if_dedicated"] = flops / 1e9 / (cpu / th);
  state.counters["gemm_peak_GFLOP/s"] = peak.wall;
  state.counters["gemm_peak_GFLOP/s_if_dedicated"] = peak.dedicated;
  state.counters["peak_share"] = flops / 1e9 / wall / peak.wall;
  state.counters["peak_share_if_dedicated"] = flops / 1e9 / (cpu / th) / peak.dedicated;
  state.counters["params_M"] = policy.num_parameters() / 1e6;
  state.counters["voxels"] = static_cast<double>(batch.clouds[0].size());
  state.counters["tokens"] = static_cast<double>(warm.tokens) / B;
  state.counters["dropped_sites"] = static_cast<double>(warm.dropped_sites) / B;
  if (prof) std::fprintf(stderr, "\n%s\n", prof->markdown(state.iterations()).c_str());
}

void BM_TrainSmall(benchmark::State& s) { run_train(s, PolicyConfig::small()); }
// The sim recipe (trainers/configs/sim.yaml) at its batch size on its kind of cloud.
void BM_TrainSim(benchmark::State& s) { run_train(s, sim_config(), true); }
void BM_TrainDefault(benchmark::State& s) { run_train(s, PolicyConfig::rise_default()); }

// range(0) = 1: with Policy::prepare_inference() (half-precision UNet weights).
void run_infer(benchmark::State& state, const PolicyConfig& cfg, bool sim = false) {
  Rng init(233);
  Policy policy(cfg, init);
  policy.eval();
  if (state.range(0)) policy.prepare_inference();
  std::vector<Cloud> obs = {sim ? sim_scene(0) : synthetic_scene(0)};
  Rng rng(3);
  policy.predict(obs, rng);
  // DQ_BENCH_PROFILE=1: per-op and per-stage times of the timed predictions on stderr.
  std::unique_ptr<ag::Profile> prof;
  if (std::getenv("DQ_BENCH_PROFILE")) prof = std::make_unique<ag::Profile>();
  Clock clk;
  for (auto _ : state) {
    ag::ProfileStage st("predict");
    benchmark::DoNotOptimize(policy.predict(obs, rng).arm.data());
  }
  double wall = clk.wall() / state.iterations(), cpu = clk.cpu_used() / state.iterations();
  int th = num_threads();
  state.counters["ms"] = 1e3 * wall;
  state.counters["ms_if_dedicated"] = 1e3 * cpu / th;
  state.counters["cpu_util"] = cpu / (th * wall);
  state.counters["GFLOP/s"] = forward_flops(cfg, obs, cfg.diffusion.num_inference_steps) / 1e9 / wall;
  if (prof) std::fprintf(stderr, "\n%s\n", prof->markdown(state.iterations()).c_str());
}
void BM_InferSmall(benchmark::State& s) { run_infer(s, PolicyConfig::small()); }
void BM_InferSim(benchmark::State& s) { run_infer(s, sim_config(), true); }
void BM_InferDefault(benchmark::State& s) { run_infer(s, PolicyConfig::rise_default()); }

// Parts of inference for the default config: the encoder + transformer readout, and one
// UNet denoiser evaluation.
void BM_DefaultReadout(benchmark::State& state) {
  PolicyConfig cfg = PolicyConfig::rise_default();
  Rng init(233);
  Policy policy(cfg, init);
  policy.eval();
  std::vector<Cloud> obs = {synthetic_scene(0)};
  Rng rng(3);
  ag::NoGrad ng;
  Clock clk;
  for (auto _ : state) benchmark::DoNotOptimize(policy.readout(obs).value().data());
  state.counters["ms"] = 1e3 * clk.wall() / state.iterations();
  state.counters["ms_if_dedicated"] = 1e3 * clk.cpu_used() / state.iterations() / num_threads();
}

// One sparse 3x3x3 convolution of the encoder, forward and forward + backward, on the batch of
// 8 synthetic scenes TrainSmall uses, at the tensor stride given (2 = the first block's level,
// where RISE's 64-channel layers run). Args: tensor stride, channels (in = out). GFLOP/s from the
// kernel map's pairs (2 · pairs · Cin · Cout per product; backward is two more).
void BM_SparseConv(benchmark::State& state) {
  const int levels = static_cast<int>(state.range(0)), C = static_cast<int>(state.range(1));
  const bool backward = state.range(2) != 0;
  std::vector<int32_t> co;
  for (int b = 0; b < 8; ++b) {
    Cloud cl = synthetic_scene(b % 4);
    for (int64_t i = 0; i < cl.size(); ++i) co.insert(co.end(), {b, cl.coords[3 * i], cl.coords[3 * i + 1], cl.coords[3 * i + 2]});
  }
  CoordSetPtr cs = std::make_shared<CoordSet>(std::move(co), 1);
  for (int l = 0; l < levels; ++l) cs = downsample(*cs);
  KernelMapPtr map = make_kernel_map(*cs, *cs, 3);
  Rng rng(5);
  Tensor x(Shape{cs->size(), C}), w(Shape{27, C, C});
  for (int64_t i = 0; i < x.numel(); ++i) x[i] = static_cast<float>(rng.normal());
  for (int64_t i = 0; i < w.numel(); ++i) w[i] = static_cast<float>(rng.normal() * 0.05);
  ag::Var vx(x, backward), vw(w, backward);
  for (auto _ : state) {
    ag::Var y = sparse_conv(vx, vw, map);
    if (backward) {
      ag::sum(y).backward();
      vx.zero_grad();
      vw.zero_grad();
    }
    benchmark::DoNotOptimize(y.value().data());
  }
  const double flops = 2.0 * map->pairs() * C * C * (backward ? 3 : 1);
  state.counters["GFLOP/s"] = benchmark::Counter(flops * state.iterations() / 1e9, benchmark::Counter::kIsRate);
  state.counters["sites"] = static_cast<double>(cs->size());
  state.counters["pairs_per_site"] = double(map->pairs()) / cs->size();
}
BENCHMARK(BM_SparseConv)->Args({2, 64, 0})->Args({2, 64, 1})->Args({3, 128, 0})->Args({3, 128, 1})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_GemmPeak(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(gemm_peak_wall());
  state.counters["GFLOP/s"] = gemm_peak().wall;
  state.counters["GFLOP/s_if_dedicated"] = gemm_peak().dedicated;
}

BENCHMARK(BM_GemmPeak)->Iterations(1)->UseRealTime();
BENCHMARK(BM_TrainSmall)->Arg(8)->Unit(benchmark::kMillisecond)->MinTime(3)->UseRealTime();
BENCHMARK(BM_TrainDefault)->Arg(8)->Unit(benchmark::kMillisecond)->MinTime(3)->UseRealTime();
BENCHMARK(BM_TrainSim)->Arg(32)->Unit(benchmark::kMillisecond)->MinTime(3)->UseRealTime();
BENCHMARK(BM_InferSmall)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(2)->UseRealTime();
BENCHMARK(BM_InferDefault)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(2)->UseRealTime();
BENCHMARK(BM_InferSim)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(2)->UseRealTime();
BENCHMARK(BM_DefaultReadout)->Unit(benchmark::kMillisecond)->MinTime(1)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
