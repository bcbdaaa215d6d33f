// Engine benchmarks: GEMM peak (plain Eigen, one core); the two GEMM kernels the ops choose
// between for few columns (small_gemm, Eigen) at the UNet's and transformer's shapes; linear forward+backward through
// the autograd engine; conv1d, attention, LayerNorm; one quantizer training step.
// Run: ./build/bench/dq_bench_engine  (threads: env DQ_THREADS, default all cores).
// GFLOP/s is reported as the "GFLOPs" counter, a rate over wall-clock time (UseRealTime), so
// multithreaded kernels are not credited with the CPU time of their helper threads.
#include <benchmark/benchmark.h>

#include <Eigen/Core>

#include "autograd/gemm.h"
#include "autograd/half.h"
#include "autograd/ops.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "nn/layers.h"
#include "optim/optim.h"
#include "quant/rvq.h"

namespace {
using namespace dq;
using ag::Var;

Tensor randn(const Shape& s, uint64_t seed, float scale = 1.0f) {
  Rng rng(seed);
  Tensor t(s);
  for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<float>(rng.normal()) * scale;
  return t;
}

void set_flops(benchmark::State& st, double flops_per_iter) {
  st.counters["GFLOPs"] = benchmark::Counter(flops_per_iter * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

// The reference: one Eigen single-precision GEMM C = A B on the calling thread.
void BM_EigenGemmPeak(benchmark::State& st) {
  const int n = static_cast<int>(st.range(0));
  Eigen::MatrixXf a = Eigen::MatrixXf::Random(n, n), b = Eigen::MatrixXf::Random(n, n), c(n, n);
  for (auto _ : st) {
    c.noalias() = a * b;
    benchmark::DoNotOptimize(c.data());
  }
  set_flops(st, 2.0 * n * n * n);
}
BENCHMARK(BM_EigenGemmPeak)->Arg(256)->Arg(512)->Arg(1024)->Arg(2048)->Unit(benchmark::kMillisecond)->UseRealTime();

// C = W · Xᵀ for W [M, K] (weights) and X [n, K] (few columns): small_gemm against Eigen's GEMM
// (autograd/gemm.h), at batch-1 UNet conv shapes (K = Cin·5), FiLM rows and transformer rows.
// Args: n, K, M. Which one wins decides kSmallGemmMaxN.
void gemm_case(benchmark::State& st, bool small) {
  const int64_t n = st.range(0), K = st.range(1), M = st.range(2);
  Tensor w = randn(Shape{M, K}, 1), x = randn(Shape{n, K}, 2), c(Shape{M, n});
  for (auto _ : st) {
    if (small) ag::small_gemm<float>(M, n, K, w.data(), x.data(), c.data(), n, 1);
    else ag::gemm<float>(false, true, M, n, K, w.data(), x.data(), c.data(), false);
    benchmark::DoNotOptimize(c.data());
  }
  set_flops(st, 2.0 * n * K * M);
}
void BM_SmallGemm(benchmark::State& st) { gemm_case(st, true); }
void BM_EigenGemm(benchmark::State& st) { gemm_case(st, false); }
#define DQ_GEMM_SHAPES(B) \
  B->Args({1, 512, 1024})->Args({16, 2560, 512})->Args({8, 2560, 1024})->Args({32, 256, 512})->Args({40, 512, 2048}) \
      ->Unit(benchmark::kMicrosecond)->UseRealTime()
DQ_GEMM_SHAPES(BENCHMARK(BM_SmallGemm));
DQ_GEMM_SHAPES(BENCHMARK(BM_EigenGemm));

// The half-precision inference kernel (autograd/half.h) as linear_half(X [n, K], W [M, K]) at
// the sim UNet's batch-1 shapes (n = horizon 16 or 8 after the downsample, K = Cin·5). Args: n, K, M.
void BM_HalfGemm(benchmark::State& st) {
  if (!ag::half_supported()) {
    st.SkipWithError("build without half-precision kernels");
    return;
  }
  const int64_t n = st.range(0), K = st.range(1), M = st.range(2);
  ag::HalfMatrix w = ag::to_half(randn(Shape{M, K}, 1));
  Tensor x = randn(Shape{n, K}, 2);
  for (auto _ : st) benchmark::DoNotOptimize(ag::linear_half(x, w, nullptr).data());
  set_flops(st, 2.0 * n * K * M);
}
BENCHMARK(BM_HalfGemm)->Args({16, 640, 128})->Args({8, 640, 256})->Args({8, 1280, 256})->Args({8, 2560, 128})
    ->Args({16, 1280, 512})->Unit(benchmark::kMicrosecond)->UseRealTime();
DQ_GEMM_SHAPES(BENCHMARK(BM_SmallGemm));

// linear(x [M, K], W [N, K], b) forward + backward (dx, dW, db): 6 M N K flops.
void BM_LinearFwdBwd(benchmark::State& st) {
  const int64_t m = st.range(0), k = st.range(1), n = st.range(2);
  Var x(randn({m, k}, 1), true), w(randn({n, k}, 2, 0.05f), true), b(Tensor::zeros({n}), true);
  for (auto _ : st) {
    auto y = ag::linear(x, w, b);
    y.backward(Tensor::full(y.shape(), 1.0f));
    x.zero_grad();
    w.zero_grad();
    b.zero_grad();
  }
  set_flops(st, 6.0 * m * n * k);
  st.counters["threads"] = num_threads();
}
BENCHMARK(BM_LinearFwdBwd)
    ->Args({256, 128, 128})
    ->Args({256, 512, 512})
    ->Args({1024, 1024, 1024})
    ->Args({2048, 2048, 2048})
    ->Args({24000, 512, 2048})  // batch 240 x 100 tokens through the transformer FFN
    ->Unit(benchmark::kMillisecond)->UseRealTime();

// UNet1D-like conv: [240, 256, 20] -> 256 channels, kernel 5, padding 2.
void BM_Conv1dFwdBwd(benchmark::State& st) {
  const int64_t N = st.range(0), C = st.range(1), L = st.range(2), K = 5;
  Var x(randn({N, C, L}, 1), true), w(randn({C, C, K}, 2, 0.02f), true), b(Tensor::zeros({C}), true);
  for (auto _ : st) {
    auto y = ag::conv1d(x, w, b, 1, 2);
    y.backward(Tensor::full(y.shape(), 1.0f));
    x.zero_grad();
    w.zero_grad();
    b.zero_grad();
  }
  set_flops(st, 6.0 * N * C * C * K * L);
}
BENCHMARK(BM_Conv1dFwdBwd)->Args({240, 256, 20})->Args({240, 512, 10})->Unit(benchmark::kMillisecond)->UseRealTime();

// Multi-head attention module (projections + fused attention), batch-first [B, L, 512], 8 heads,
// half the batch with padded keys.
void BM_MultiheadAttentionFwdBwd(benchmark::State& st) {
  const int64_t B = st.range(0), L = st.range(1), E = 512;
  Rng rng(3);
  nn::MultiheadAttention mha(E, 8, rng);
  Var x(randn({B, L, E}, 1), true);
  MaskTensor mask = MaskTensor::zeros({B, L});
  for (int64_t bi = 0; bi < B; bi += 2)
    for (int64_t j = L / 2; j < L; ++j) mask[bi * L + j] = 1;
  for (auto _ : st) {
    auto y = mha.forward(x, x, x, mask);
    y.backward(Tensor::full(y.shape(), 1.0f));
    x.zero_grad();
    mha.zero_grad();
  }
  double proj = 2.0 * B * L * E * E * 4;  // q, k, v, out projections
  double att = 2.0 * B * L * L * E * 2;   // scores + weighted sum
  set_flops(st, 3 * (proj + att));
}
BENCHMARK(BM_MultiheadAttentionFwdBwd)->Args({16, 100})->Args({64, 100})->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_LayerNormFwdBwd(benchmark::State& st) {
  const int64_t R = st.range(0), D = st.range(1);
  Var x(randn({R, D}, 1), true), w(Tensor::full({D}, 1.0f), true), b(Tensor::zeros({D}), true);
  for (auto _ : st) {
    auto y = ag::layer_norm(x, w, b);
    y.backward(Tensor::full(y.shape(), 1.0f));
    x.zero_grad();
    w.zero_grad();
    b.zero_grad();
  }
  st.SetBytesProcessed(static_cast<int64_t>(st.iterations()) * R * D * 4 * 5);
}
BENCHMARK(BM_LayerNormFwdBwd)->Args({24000, 512})->Args({256, 128})->Unit(benchmark::kMicrosecond)->UseRealTime();

// One residual VQ-VAE training step at the defaults (batch 256, 6-D states, K = 16):
// forward, backward, Adam. 1500 epochs on 15,000 states = 88,500 of these.
void BM_QuantizerStep(benchmark::State& st) {
  quant::RvqConfig cfg;
  cfg.hidden = static_cast<int>(st.range(0));
  cfg.depth = static_cast<int>(st.range(1));
  Rng rng(1);
  quant::ResidualVQVAE m(cfg, rng);
  optim::Adam adam(m.parameters(), 3e-4);
  Tensor x = randn({256, 6}, 4);
  for (auto _ : st) {
    adam.zero_grad();
    auto o = m.forward(x);
    o.loss.backward();
    adam.step();
  }
  st.counters["steps_per_s"] = benchmark::Counter(1, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_QuantizerStep)->Args({128, 1})->Args({64, 1})->Args({64, 2})->Args({128, 2})->Unit(benchmark::kMicrosecond)->UseRealTime();

// Per-op overhead: a chain of tiny elementwise ops with backward.
void BM_TinyOpOverhead(benchmark::State& st) {
  Var a(randn({8}, 1), true);
  for (auto _ : st) {
    Var h = a;
    for (int i = 0; i < 100; ++i) h = ag::add_scalar(h, 0.5);
    ag::sum(h).backward();
    a.zero_grad();
  }
  st.counters["ops_per_s"] = benchmark::Counter(102, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_TinyOpOverhead)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
