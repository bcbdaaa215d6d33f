// The quantizer target: `dq quantize` defaults (2 x 4 codes, 1500 epochs, batch 256, Adam
// 3e-4) on 15,000 synthetic 6-D hand states; reports wall time, codes used and the MSE
// through the codes against the k-means K-point bound. One iteration (~15-25 s).
// Run: ./build/bench/dq_bench_quant
#include <benchmark/benchmark.h>

#include <algorithm>
#include <numeric>

#include "core/rng.h"
#include "quant/kmeans.h"
#include "quant/rvq.h"
#include "trainers/quantizer_trainer.h"

namespace {
using namespace dq;

// Hand states of three grasp types: each closes along its own joint synergy from open (30%
// of the frames hold open, 30% hold closed, the rest in transit), with a fixed thumb
// rotation per type and 0.02 rad sensor noise.
Eigen::MatrixXd synthetic_hand_states(int n, uint64_t seed) {
  const double syn[3][6] = {{1.2, 1.3, 1.3, 1.2, 1.1, 0.3}, {0.9, 1.4, 0.2, 0.1, 0.1, 1.2}, {0.3, 1.1, 1.2, 1.3, 1.3, 0.9}};
  Rng rng(seed);
  Eigen::MatrixXd x(n, 6);
  for (int i = 0; i < n; ++i) {
    int t = static_cast<int>(rng.below(3));
    double s = std::clamp((rng.uniform() - 0.3) / 0.4, 0.0, 1.0);
    for (int j = 0; j < 5; ++j) x(i, j) = syn[t][j] * s + 0.02 * rng.normal();
    x(i, 5) = syn[t][5] + 0.02 * rng.normal();
  }
  return x;
}

void BM_Quantize15kStates1500Epochs(benchmark::State& st) {
  Eigen::MatrixXd x = synthetic_hand_states(15000, 3);
  quant::Normalizer norm = quant::Normalizer::fit(x);
  Eigen::MatrixXd z = norm.apply(x);
  Rng krng(1);
  double bound = quant::kmeans(x, 16, krng, 4, 100).mse;
  for (auto _ : st) {
    Rng rng(0);
    quant::ResidualVQVAE m(quant::RvqConfig{}, rng);
    trainers::QuantizerTrainOptions opt;
    auto stats = trainers::train_quantizer(m, z, opt, rng);
    st.PauseTiming();
    auto codes = m.encode_combined(quant::to_tensor(z));
    Eigen::MatrixXd cb = norm.invert(quant::to_matrix(m.decode_all()));
    std::vector<int> used(16, 0);
    double se = 0;
    for (int64_t i = 0; i < x.rows(); ++i) {
      se += (x.row(i) - cb.row(codes[i])).squaredNorm();
      used[codes[i]] = 1;
    }
    double mse = se / (6.0 * x.rows());
    st.counters["codes_used"] = std::accumulate(used.begin(), used.end(), 0);
    st.counters["mse"] = mse;
    st.counters["kmeans_mse"] = bound;
    st.counters["ratio"] = mse / bound;
    st.counters["steps"] = static_cast<double>(stats.steps);
    st.ResumeTiming();
  }
}
BENCHMARK(BM_Quantize15kStates1500Epochs)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
