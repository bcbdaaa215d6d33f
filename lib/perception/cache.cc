#include "perception/cache.h"

#include <cstring>

#include <fmt/format.h>

#include "core/error.h"
#include "core/hash.h"
#include "core/parallel.h"
#include "core/version.h"
#include "data_formats/npy.h"

namespace dq::perception {

using nlohmann::json;

json CloudConfig::to_json() const {
  return {{"voxel_size", voxel_size},
          {"workspace_min", {workspace.min.x(), workspace.min.y(), workspace.min.z()}},
          {"workspace_max", {workspace.max.x(), workspace.max.y(), workspace.max.z()}},
          {"stride", backproject.stride},
          {"min_depth_m", backproject.min_depth_m},
          {"max_depth_m", backproject.max_depth_m},
          {"cameras", cameras},
          {"frame", "base"}};
}

CloudConfig CloudConfig::from_json(const json& j, const std::string& where) {
  try {
    CloudConfig c;
    c.voxel_size = j.at("voxel_size").get<float>();
    auto mn = j.at("workspace_min").get<std::vector<float>>(), mx = j.at("workspace_max").get<std::vector<float>>();
    if (mn.size() != 3 || mx.size() != 3) throw Error(where, "workspace bounds need 3 numbers each");
    c.workspace.min = {mn[0], mn[1], mn[2]};
    c.workspace.max = {mx[0], mx[1], mx[2]};
    c.backproject.stride = j.value("stride", 1);
    c.backproject.min_depth_m = j.value("min_depth_m", 0.1f);
    c.backproject.max_depth_m = j.value("max_depth_m", 3.0f);
    c.cameras = j.value("cameras", std::vector<std::string>{});
    return c;
  } catch (const json::exception& e) {
    throw Error(where, std::string("bad cloud settings: ") + e.what());
  }
}

std::string CloudConfig::key() const { return sha256_hex(to_json().dump()).substr(0, 12); }

std::string cache_name(const CloudConfig& cfg) { return "cloud_" + cfg.key(); }

PointCloud EpisodeClouds::frame(int64_t i) const {
  PointCloud c;
  const int64_t b = offsets.at(i), n = offsets.at(i + 1) - b;
  c.xyz.resize(n, 3);
  c.rgb.resize(n, 3);
  const float* p = rows + 7 * b;
  for (int64_t r = 0; r < n; ++r, p += 7)
    for (int k = 0; k < 3; ++k) {
      c.xyz(r, k) = p[1 + k];
      c.rgb(r, k) = p[4 + k];
    }
  return c;
}

EpisodeClouds load_or_build_clouds(const episode::Episode& ep, const CloudConfig& cfg, bool write_cache, bool* built) {
  const std::string name = cache_name(cfg);
  if (built) *built = false;
  EpisodeClouds out;
  if (episode::has_derived(ep, name)) {
    try {
      auto m = episode::map_derived(ep, name);
      npy::Header h = npy::parse_header(m->data(), m->size(), name);
      if (h.dtype != "<f4" || h.shape.size() != 2 || h.shape[1] != 7)
        throw Error((ep.dir() / "derived" / (name + ".npy")).string(), "cloud cache must be float32 N x 7");
      if (h.data_offset % alignof(float)) throw Error(name, "cloud cache data is not aligned");
      const int64_t n = h.shape[0];
      const float* p = reinterpret_cast<const float*>(m->data() + h.data_offset);
      out.offsets.assign(static_cast<size_t>(ep.num_frames()) + 1, 0);
      int64_t last = 0;
      for (int64_t r = 0; r < n; ++r) {
        const int64_t f = static_cast<int64_t>(p[7 * r]);
        if (f < last || f >= ep.num_frames()) throw Error(name, "cloud cache frame index out of order or range");
        last = f;
        out.offsets[f + 1]++;
      }
      for (size_t i = 1; i < out.offsets.size(); ++i) out.offsets[i] += out.offsets[i - 1];
      out.rows = p;
      out.storage = m;
      return out;
    } catch (const Error& e) {
      // Stale (the episode changed) or damaged: rebuild below.
    }
  }
  std::vector<int> cams;
  for (const auto& cname : cfg.cameras) {
    int found = -1;
    for (int c = 0; c < static_cast<int>(ep.meta().cameras.size()); ++c)
      if (ep.meta().cameras[c].name == cname) found = c;
    if (found < 0) throw Error(ep.dir().string(), "episode has no camera named '" + cname + "'");
    cams.push_back(found);
  }
  const int64_t nf = ep.num_frames();
  std::vector<VoxelCloud> frames(static_cast<size_t>(nf));
  parallel_for(nf, 1, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i)
      frames[i] = voxelize(episode_cloud(ep, i, cfg.workspace, cfg.backproject, cams), cfg.voxel_size);
  });
  out.offsets.assign(static_cast<size_t>(nf) + 1, 0);
  for (int64_t i = 0; i < nf; ++i) out.offsets[i + 1] = out.offsets[i] + frames[i].size();
  const int64_t n = out.offsets.back();
  auto flat_ptr = std::make_shared<std::vector<float>>(static_cast<size_t>(n) * 7);
  std::vector<float>& flat = *flat_ptr;
  for (int64_t i = 0; i < nf; ++i) {
    for (int64_t r = 0; r < frames[i].size(); ++r) {
      float* q = &flat[7 * (out.offsets[i] + r)];
      q[0] = static_cast<float>(i);
      for (int k = 0; k < 3; ++k) {
        q[1 + k] = frames[i].xyz(r, k);
        q[4 + k] = frames[i].rgb(r, k);
      }
    }
  }
  out.rows = flat.data();
  out.storage = flat_ptr;
  if (built) *built = true;
  if (write_cache)
    episode::write_derived(ep, name, npy::serialize(npy::from_floats(flat, {n, 7})),
                           {{"producer", "dq perception cloud cache"}, {"settings", cfg.to_json()},
                            {"columns", {"frame", "x", "y", "z", "r", "g", "b"}}, {"dq_version", version()}});
  return out;
}

}  // namespace dq::perception
