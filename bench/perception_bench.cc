// Perception benchmarks: back-projection of a 640x480 depth frame, and voxelisation of a merged
// two-camera cloud at 5 mm with dq's hash voxeliser vs PCL's VoxelGrid.
//   ./build/bench/dq_bench_perception
#include <benchmark/benchmark.h>

#include "perception/cloud.h"
#include "perception/internal/pcl_voxel.h"
#include "perception/voxel.h"
#include "tests/perception/scene.h"

namespace {

using namespace dq::perception;

struct Scene {
  std::vector<dq::episode::CameraInfo> cams;
  std::vector<cv::Mat> depth, color;
  PointCloud merged;
  std::vector<float> flat;
  static Scene& get() {
    static Scene s;
    return s;
  }

 private:
  Scene() {
    cams = {testing::look_at_camera("a", {1.0, -0.6, 0.7}, {0.3, 0, 0}, 640, 480),
            testing::look_at_camera("b", {-0.4, 0.7, 0.9}, {0.3, 0, 0}, 640, 480)};
    std::vector<PointCloud> parts;
    Box ws;
    ws.min = {-0.2f, -0.5f, -0.05f};
    ws.max = {0.8f, 0.5f, 0.5f};
    for (auto& c : cams) {
      cv::Mat d, col;
      testing::render_plane(c, &d, &col);
      depth.push_back(d);
      color.push_back(col);
      PointCloud p = backproject(d, col, c);
      transform_in_place(p, c.base_T_cam);
      parts.push_back(crop(p, ws));
    }
    merged = concat(parts);
    for (int64_t i = 0; i < merged.size(); ++i)
      for (int k = 0; k < 6; ++k) flat.push_back(k < 3 ? merged.xyz(i, k) : merged.rgb(i, k - 3));
  }
};

void BM_Backproject640x480(benchmark::State& state) {
  auto& s = Scene::get();
  for (auto _ : state) {
    PointCloud p = backproject(s.depth[0], s.color[0], s.cams[0]);
    transform_in_place(p, s.cams[0].base_T_cam);
    benchmark::DoNotOptimize(p);
  }
}
BENCHMARK(BM_Backproject640x480)->Unit(benchmark::kMillisecond);

void BM_VoxelizeDq5mm(benchmark::State& state) {
  auto& s = Scene::get();
  int64_t voxels = 0;
  for (auto _ : state) voxels = voxelize(s.merged, 0.005f).size();
  state.counters["points"] = static_cast<double>(s.merged.size());
  state.counters["voxels"] = static_cast<double>(voxels);
}
BENCHMARK(BM_VoxelizeDq5mm)->Unit(benchmark::kMillisecond);

void BM_VoxelizePclVoxelGrid5mm(benchmark::State& state) {
  auto& s = Scene::get();
  size_t voxels = 0;
  for (auto _ : state) voxels = internal::voxelize_pcl(s.flat, 0.005f).size() / 6;
  state.counters["points"] = static_cast<double>(s.merged.size());
  state.counters["voxels"] = static_cast<double>(voxels);
}
BENCHMARK(BM_VoxelizePclVoxelGrid5mm)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
