// dq/perception: the per-episode cache of voxelised clouds, kept as derived episode data
// (derived/cloud_<key>.npy + .json, see lib/data_formats/EPISODE.md), so training does not redo
// back-projection and voxelisation every epoch. The key is a hash of the cloud settings; a cache
// whose episode changed since is stale and rebuilt.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data_formats/episode.h"
#include "perception/cloud.h"
#include "perception/voxel.h"

namespace dq::perception {

struct CloudConfig {
  float voxel_size = 0.005f;
  Box workspace;                    // crop box in the base frame
  BackprojectOptions backproject;
  std::vector<std::string> cameras; // camera names to use; empty = every camera with depth
  nlohmann::json to_json() const;
  static CloudConfig from_json(const nlohmann::json& j, const std::string& where);
  std::string key() const;          // 12 hex digits of SHA-256 over to_json()
};
// CloudConfig inside a field table (core/config_table.h): its own reader and writer.
inline nlohmann::json table_to_json(const CloudConfig& c) { return c.to_json(); }
inline void table_from_json(const nlohmann::json& j, CloudConfig& c, const std::string& where) {
  c = CloudConfig::from_json(j, where);
}

// The voxel-down-sampled cloud of every frame of one episode (points at voxel means).
// The points stay in the cache's layout, rows of 7 floats (frame, x, y, z, r, g, b): a cache
// loaded from disk is mapped, not copied, so processes training on the same data (MPI ranks
// on one machine) share its pages and each reads only the frames it uses; a cache just built
// is held in memory.
struct EpisodeClouds {
  std::vector<int64_t> offsets;  // frame i is rows [offsets[i], offsets[i+1])
  std::shared_ptr<const void> storage;  // owns `rows`
  const float* rows = nullptr;
  int64_t num_frames() const { return static_cast<int64_t>(offsets.size()) - 1; }
  PointCloud frame(int64_t i) const;
};

// Loads the cache for `cfg`, or builds it (in parallel over frames) and, if write_cache, stores
// it as derived data. Sets *built when it had to build.
EpisodeClouds load_or_build_clouds(const episode::Episode& ep, const CloudConfig& cfg, bool write_cache = true,
                                   bool* built = nullptr);

std::string cache_name(const CloudConfig& cfg);  // "cloud_<key>"

}  // namespace dq::perception
