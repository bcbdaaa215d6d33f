// Core benchmarks: SHA-256 throughput (core/hash.h, what every run and every MPI rank pays to
// fingerprint its inputs and cloud caches at start) and CRC-32 (every low-dim record).
//   ./build/bench/dq_bench_core
// The "bytes_per_second" column is the rate. Figures are reported in issue notes, never asserted.
#include <benchmark/benchmark.h>

#include <string>

#include "core/hash.h"

namespace {

void BM_Sha256(benchmark::State& st) {
  const std::string data(static_cast<size_t>(st.range(0)), 'x');
  for (auto _ : st) {
    dq::Sha256 h;
    h.update(data);
    benchmark::DoNotOptimize(h.digest());
  }
  st.SetBytesProcessed(static_cast<int64_t>(st.iterations()) * st.range(0));
}
BENCHMARK(BM_Sha256)->Arg(4096)->Arg(1 << 20)->Arg(16 << 20)->UseRealTime();

void BM_Crc32(benchmark::State& st) {
  const std::string data(static_cast<size_t>(st.range(0)), 'x');
  for (auto _ : st) benchmark::DoNotOptimize(dq::crc32(data.data(), data.size()));
  st.SetBytesProcessed(static_cast<int64_t>(st.iterations()) * st.range(0));
}
BENCHMARK(BM_Crc32)->Arg(1 << 20)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
