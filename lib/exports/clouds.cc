#include <fmt/format.h>

#include "core/error.h"
#include "exports/dataset_export.h"
#include "perception/voxel.h"

namespace dq::exports {

std::vector<float> fixed_size_cloud(const episode::Episode& ep, int64_t i, const perception::CloudConfig& cfg, int n) {
  std::vector<int> cams;
  for (const auto& name : cfg.cameras) {
    int k = -1;
    for (size_t c = 0; c < ep.meta().cameras.size(); ++c)
      if (ep.meta().cameras[c].name == name) k = static_cast<int>(c);
    if (k < 0) throw Error(ep.dir().string(), "no camera '" + name + "' for the cloud");
    cams.push_back(k);
  }
  const auto v = perception::voxelize(perception::episode_cloud(ep, i, cfg.workspace, cfg.backproject, cams), cfg.voxel_size);
  std::vector<float> out(static_cast<size_t>(n) * 6, 0.f);
  const int64_t m = v.size();
  if (m == 0) return out;
  for (int64_t j = 0; j < n; ++j) {
    const int64_t src = m >= n ? j * m / n : j % m;
    for (int k = 0; k < 3; ++k) {
      out[6 * j + k] = v.xyz(src, k);
      out[6 * j + 3 + k] = v.rgb(src, k);
    }
  }
  return out;
}

}  // namespace dq::exports
