// dq/exports: a dq dataset in the formats other labs' tools load (docs/commands.md "Exports for other tools"):
//   zarr       Diffusion Policy / DP3 / UMI replay buffer (zarr v2 directory store, Blosc lz4)
//   robomimic  robomimic's HDF5 (data/demo_N/{obs, actions, rewards, dones, states}, mask/)
//   mcap       one MCAP file per episode (JSON channels; Foxglove, Rerun open it)
//   lerobot    LeRobotDataset v2.1 (parquet per episode, meta/*.jsonl, info.json, MP4 per camera)
// Every export keeps the numbers as the episodes hold them (float64 poses and joints, radians,
// metres, seconds); what each layout adds or idealises is said at its function.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "data_formats/episode.h"
#include "exports/video.h"
#include "perception/cache.h"

namespace dq::exports {

struct ExportOptions {
  std::vector<std::filesystem::path> episodes;  // episode folders, in export order
  std::string dataset;                          // the source dataset (recorded in the metadata)
  bool images = false;                          // colour images per camera (zarr, robomimic)
  int cloud_points = 0;                         // > 0: each frame's cloud, resampled to this many points
  perception::CloudConfig cloud;                // crop box, voxel size, cameras of those clouds
  VideoCodec video = VideoCodec::h264;          // lerobot's camera videos
  std::vector<std::string> valid;               // robomimic: episodes in mask/valid (the rest: mask/train)
};

// The per-frame layout shared by the exports: state = tcp (7) + hand (6); action = action_tcp (7)
// + action_hand (6), both x y z qw qx qy qz then kHandJointNames order.
inline constexpr int kStateDim = 13;

// Cloud of frame i resampled to n points (rows x y z r g b, rgb 0..1): the voxelised cloud
// (voxel means, sorted), n evenly spaced voxels, or every voxel repeated in order when there are
// fewer than n. An empty cloud gives zeros.
std::vector<float> fixed_size_cloud(const episode::Episode& ep, int64_t i, const perception::CloudConfig& cfg, int n);

// Writes `out` (a directory; must not exist or be empty). Throws dq::Error naming the file.
void export_zarr(const ExportOptions& o, const std::filesystem::path& out);
void export_robomimic(const ExportOptions& o, const std::filesystem::path& out);
void export_mcap(const ExportOptions& o, const std::filesystem::path& out);
void export_lerobot(const ExportOptions& o, const std::filesystem::path& out);

}  // namespace dq::exports
