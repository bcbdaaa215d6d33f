// Episode I/O benchmarks: writer throughput with two 640x480 RGB-D cameras, and random-access
// read time of one frame (low-dim record and both cameras' images).
//   ./build/bench/dq_bench_episode
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include <opencv2/imgproc.hpp>

#include "core/parallel.h"
#include "data_formats/episode.h"
#include "tests/testing/episodes.h"

namespace {

namespace stdfs = std::filesystem;
using namespace dq::episode;

stdfs::path bench_dir(const std::string& tag) {
  auto p = stdfs::temp_directory_path() / ("dq-bench-" + tag + "-" + std::to_string(::getpid()));
  stdfs::remove_all(p);
  return p;
}

// A camera-like image: smooth gradients, texture and noise, so PNG sizes are realistic.
std::vector<CameraFrame> realistic_images(const Meta& m, int i) {
  std::vector<CameraFrame> out;
  std::mt19937 gen(i);
  for (size_t c = 0; c < m.cameras.size(); ++c) {
    int w = m.cameras[c].width, h = m.cameras[c].height;
    CameraFrame f;
    f.color.create(h, w, CV_8UC3);
    f.depth.create(h, w, CV_16UC1);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        f.color.at<cv::Vec3b>(y, x) = cv::Vec3b((x + i) & 255, (y * 2) & 255, ((x ^ y) + c * 40) & 255);
        f.depth.at<uint16_t>(y, x) = static_cast<uint16_t>(600 + y + (x % 64 < 32 ? 150 : 0));
      }
    cv::Mat noise(h, w, CV_8UC3);
    cv::randu(noise, 0, 8);
    f.color += noise;
    out.push_back(f);
  }
  return out;
}

void BM_WriterTwoRgbdCameras640x480(benchmark::State& state) {
  auto meta = dq::testing::synthetic_meta(2, 640, 480);
  auto images = realistic_images(meta, 0);
  WriterOptions opt;
  opt.png_compression = static_cast<int>(state.range(0));
  opt.sync = "close";
  int64_t frames = 0, bytes = 0;
  for (auto _ : state) {
    state.PauseTiming();
    auto dir = bench_dir("write");
    state.ResumeTiming();
    {
      Writer w(dir, meta, opt);
      for (int i = 0; i < 20; ++i) w.append(dq::testing::synthetic_frame(i), images);
      w.close({});
    }
    frames += 20;
    state.PauseTiming();
    for (auto& e : stdfs::recursive_directory_iterator(dir))
      if (e.is_regular_file()) bytes += static_cast<int64_t>(e.file_size());
    stdfs::remove_all(dir);
    state.ResumeTiming();
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["MB/frame"] = static_cast<double>(bytes) / frames / 1e6;
  state.counters["threads"] = dq::num_threads();
}
BENCHMARK(BM_WriterTwoRgbdCameras640x480)->Arg(1)->Arg(3)->Arg(6)->Unit(benchmark::kMillisecond)->UseRealTime();

class ReadFixture {
 public:
  static ReadFixture& get() {
    static ReadFixture f;
    return f;
  }
  stdfs::path dir;
  int64_t n = 200;

 private:
  ReadFixture() {
    dir = bench_dir("read");
    auto meta = dq::testing::synthetic_meta(2, 640, 480);
    auto images = realistic_images(meta, 1);
    Writer w(dir, meta);
    for (int64_t i = 0; i < n; ++i) w.append(dq::testing::synthetic_frame(i), images);
    w.close({});
  }
};

void BM_OpenEpisode200Frames(benchmark::State& state) {
  auto& fx = ReadFixture::get();
  for (auto _ : state) benchmark::DoNotOptimize(Episode::open(fx.dir));
}
BENCHMARK(BM_OpenEpisode200Frames)->Unit(benchmark::kMicrosecond);

void BM_RandomAccessFrame(benchmark::State& state) {
  auto& fx = ReadFixture::get();
  Episode ep = Episode::open(fx.dir);
  std::mt19937 gen(7);
  for (auto _ : state) {
    int64_t i = gen() % ep.num_frames();
    const Frame& f = ep.frame(i);
    benchmark::DoNotOptimize(f);
    for (int c = 0; c < 2; ++c) benchmark::DoNotOptimize(ep.images(i, c));
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RandomAccessFrame)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RandomAccessLowdimOnly(benchmark::State& state) {
  auto& fx = ReadFixture::get();
  Episode ep = Episode::open(fx.dir);
  std::mt19937 gen(7);
  for (auto _ : state) benchmark::DoNotOptimize(ep.frame(gen() % ep.num_frames()));
}
BENCHMARK(BM_RandomAccessLowdimOnly);

}  // namespace

BENCHMARK_MAIN();
