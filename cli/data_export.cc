// dq data export: low-dim data of a dataset to a numpy .npz bundle or CSV, or the whole dataset
// in a format of the field (exports/dataset_export.h): zarr, robomimic, mcap, lerobot.
#include <algorithm>
#include <array>
#include <cstdio>
#include <fstream>
#include <memory>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/progress.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "exports/dataset_export.h"
#include "trainers/policy_trainer.h"

namespace dq::cli {
namespace {

struct Opts {
  std::string dir, out, format, task, split = "", part = "train", video_format = "h264";
  bool images = false;
  int clouds = 0;
};

// The crop and voxel size of the built-in "sim" training config (the shipped policy's), for
// --clouds.
perception::CloudConfig export_cloud_config() {
  trainers::TrainOptions t;
  t.config = "sim";
  const auto d = trainers::resolve_train_config(t).at("data");
  perception::CloudConfig c;
  c.voxel_size = d.at("voxel_size");
  for (int k = 0; k < 3; ++k) c.workspace.min[k] = d.at("workspace_min")[k], c.workspace.max[k] = d.at("workspace_max")[k];
  c.backproject.min_depth_m = d.at("min_depth_m");
  c.backproject.max_depth_m = d.at("max_depth_m");
  c.backproject.stride = d.at("stride");
  return c;
}

int run_field_export(const Opts& o, const episode::Dataset& ds, const std::vector<std::string>& names) {
  exports::ExportOptions e;
  e.dataset = o.dir;
  for (const auto& name : names) {
    if (!o.task.empty() && episode::Episode::open(ds.dir() / name).meta().task != o.task) continue;
    e.episodes.push_back(ds.dir() / name);
  }
  if (e.episodes.empty()) throw Error(o.dir, "no episodes to export" + (o.task.empty() ? "" : " for task '" + o.task + "'"));
  e.images = o.images;
  e.cloud_points = o.clouds;
  if (o.clouds < 0) throw UsageError("--clouds must be >= 0");
  if (o.clouds > 0) e.cloud = export_cloud_config();
  e.video = exports::parse_video_codec(o.video_format);
  if (e.video == exports::VideoCodec::png && o.format == "lerobot") throw UsageError("--video-format png: LeRobot needs videos (h264 or av1)");
  // robomimic's mask/valid: the split's validation episodes (the default split when it exists).
  const std::string split = o.split.empty() ? "default" : o.split;
  if (std::filesystem::exists(ds.dir() / "splits" / (split + ".json"))) e.valid = ds.split(split, "val");
  if (o.format == "zarr") exports::export_zarr(e, o.out);
  else if (o.format == "robomimic") exports::export_robomimic(e, o.out);
  else if (o.format == "mcap") exports::export_mcap(e, o.out);
  else exports::export_lerobot(e, o.out);
  log::info("wrote {} episodes to {} ({})", e.episodes.size(), o.out, o.format);
  return 0;
}

int run_export(const Opts& o) {
  auto ds = episode::Dataset::open(o.dir);
  std::vector<std::string> names;
  if (!o.split.empty()) names = ds.split(o.split, o.part);
  else for (const auto& e : ds.episodes()) names.push_back(e.name);
  std::string format = o.format;
  if (format.empty()) format = o.out.ends_with(".csv") ? "csv" : o.out.ends_with(".hdf5") ? "robomimic"
                             : o.out.ends_with(".zarr") ? "zarr" : "npz";
  if (format == "zarr" || format == "robomimic" || format == "mcap" || format == "lerobot") {
    if (format == "robomimic" && !o.split.empty()) {  // both parts, told apart by mask/train and mask/valid
      names = ds.split(o.split, "train");
      for (const auto& v : ds.split(o.split, "val")) names.push_back(v);
    }
    Opts f = o;
    f.format = format;
    return run_field_export(f, ds, names);
  }
  if (format != "csv" && format != "npz") throw UsageError("--format must be npz, csv, zarr, robomimic, mcap or lerobot");

  std::vector<int32_t> ep_index, seq;
  std::vector<double> t, tcp, hand, action_tcp, action_hand, joints;
  std::vector<int32_t> clutch, buttons;
  std::vector<std::array<float, episode::kMaxCameras>> ages;  // per frame, every camera slot
  std::vector<std::string> ep_names;
  int arm_dof = -1, cameras = 0;
  Progress prog("export", static_cast<int64_t>(names.size()), "episodes");
  std::string csv;
  for (const auto& name : names) {
    auto ep = episode::Episode::open(ds.dir() / name);
    if (!o.task.empty() && ep.meta().task != o.task) { prog.advance(); continue; }
    if (arm_dof < 0) arm_dof = ep.meta().arm_dof;
    if (ep.meta().arm_dof != arm_dof)
      throw Error(ep.dir().string(), fmt::format("arm_dof {} differs from earlier episodes ({})", ep.meta().arm_dof, arm_dof));
    int32_t ei = static_cast<int32_t>(ep_names.size());
    ep_names.push_back(name);
    cameras = std::max(cameras, static_cast<int>(ep.meta().cameras.size()));
    for (const auto& f : ep.frames()) {
      ep_index.push_back(ei);
      seq.push_back(static_cast<int32_t>(f.seq));
      t.push_back(f.t);
      tcp.insert(tcp.end(), f.tcp.begin(), f.tcp.end());
      joints.insert(joints.end(), f.joints.begin(), f.joints.end());
      hand.insert(hand.end(), f.hand.begin(), f.hand.end());
      action_tcp.insert(action_tcp.end(), f.action_tcp.begin(), f.action_tcp.end());
      action_hand.insert(action_hand.end(), f.action_hand.begin(), f.action_hand.end());
      clutch.push_back(f.clutch);
      buttons.push_back(static_cast<int32_t>(f.buttons));
      ages.push_back(f.image_age_ms);
    }
    prog.advance();
  }
  prog.finish();
  if (ep_names.empty()) throw Error(o.dir, "no episodes to export" + (o.task.empty() ? "" : " for task '" + o.task + "'"));
  const int64_t n = static_cast<int64_t>(t.size());
  // Each camera's image age at the frame's state read (ms; NaN: not measured, or an episode with
  // fewer cameras), as many columns as the episode with the most cameras.
  std::vector<float> image_age_ms;
  image_age_ms.reserve(static_cast<size_t>(n * cameras));
  for (const auto& a : ages) image_age_ms.insert(image_age_ms.end(), a.begin(), a.begin() + cameras);
  if (format == "npz") {
    std::string names_blob;
    size_t width = 1;
    for (auto& s : ep_names) width = std::max(width, s.size());
    npy::Array names_arr;
    names_arr.dtype = "|u1";
    names_arr.shape = {static_cast<int64_t>(ep_names.size()), static_cast<int64_t>(width)};
    names_arr.data.assign(ep_names.size() * width, 0);
    for (size_t i = 0; i < ep_names.size(); ++i) std::copy(ep_names[i].begin(), ep_names[i].end(), names_arr.data.begin() + i * width);
    npy::save_npz(o.out, {{"episode", npy::from_int32(ep_index, {n})},
                          {"seq", npy::from_int32(seq, {n})},
                          {"t", npy::from_doubles(t, {n})},
                          {"tcp", npy::from_doubles(tcp, {n, 7})},
                          {"joints", npy::from_doubles(joints, {n, arm_dof})},
                          {"hand", npy::from_doubles(hand, {n, episode::kHandDof})},
                          {"action_tcp", npy::from_doubles(action_tcp, {n, 7})},
                          {"action_hand", npy::from_doubles(action_hand, {n, episode::kHandDof})},
                          {"clutch", npy::from_int32(clutch, {n})},
                          {"buttons", npy::from_int32(buttons, {n})},
                          {"image_age_ms", npy::from_floats(image_age_ms, {n, cameras})},
                          {"episode_names", names_arr}});
  } else {
    std::string s = "episode,seq,t,x,y,z,qw,qx,qy,qz";
    for (int j = 0; j < arm_dof; ++j) s += fmt::format(",joint{}", j);
    for (auto* h : episode::kHandJointNames) s += fmt::format(",hand_{}", h);
    s += ",action_x,action_y,action_z,action_qw,action_qx,action_qy,action_qz";
    for (auto* h : episode::kHandJointNames) s += fmt::format(",action_hand_{}", h);
    s += ",clutch,buttons";
    for (int c = 0; c < cameras; ++c) s += fmt::format(",image_age_ms_{}", c);
    s += "\n";
    for (int64_t i = 0; i < n; ++i) {
      s += fmt::format("{},{},{:.9g}", ep_names[ep_index[i]], seq[i], t[i]);
      for (int k = 0; k < 7; ++k) s += fmt::format(",{:.9g}", tcp[i * 7 + k]);
      for (int k = 0; k < arm_dof; ++k) s += fmt::format(",{:.9g}", joints[i * arm_dof + k]);
      for (int k = 0; k < 6; ++k) s += fmt::format(",{:.9g}", hand[i * 6 + k]);
      for (int k = 0; k < 7; ++k) s += fmt::format(",{:.9g}", action_tcp[i * 7 + k]);
      for (int k = 0; k < 6; ++k) s += fmt::format(",{:.9g}", action_hand[i * 6 + k]);
      s += fmt::format(",{},{}", clutch[i], buttons[i]);
      for (int c = 0; c < cameras; ++c) s += fmt::format(",{:.9g}", image_age_ms[i * cameras + c]);
      s += "\n";
    }
    fs::atomic_write(o.out, s, false);
  }
  log::info("wrote {} frames of {} episodes to {}", n, ep_names.size(), o.out);
  return 0;
}

CommandSpec spec() {
  return {"data export",
          "Export a dataset: low-dim .npz / CSV, or zarr, robomimic, mcap, lerobot for other tools",
          "The .npz holds one array per field, frames of all episodes stacked, with 'episode'\n"
          "(index into 'episode_names', a uint8 matrix of names) and 'seq' per frame:\n"
          "  d = np.load('out.npz'); d['hand'].shape == (frames, 6)\n"
          "CSV has one row per frame with a header. Hand values are radians in ROHand order.\n"
          "image_age_ms (frames x cameras, float32; CSV image_age_ms_<camera index>): each camera's\n"
          "image age at the frame's state read (EPISODE.md), NaN where not measured.\n"
          "--format zarr: Diffusion Policy / DP3's replay buffer (data/<key>, meta/episode_ends; Blosc lz4);\n"
          "robomimic: its HDF5 (data/demo_N/{obs,next_obs,actions,rewards,dones,states}, mask/train|valid\n"
          "from the split, both of its parts); mcap: one .mcap per episode (Foxglove, Rerun); lerobot: LeRobotDataset v2.1.\n"
          "--images adds colour images (zarr, robomimic; mcap and lerobot always have them), --clouds N\n"
          "each frame's cloud as N points x y z r g b (the sim training config's crop and voxels).\n"
          "The layouts: docs/commands.md \"Exports for other tools\".",
          {"dq data export sample_data/pick_place -o lowdim.npz", "dq data export dataset/ --split default --part val -o val.csv",
           "dq data export sample_data/pick_place --format zarr --images --clouds 1024 -o out/pick_place.zarr",
           "dq data export sample_data/pick_place --format robomimic -o out/pick_place.hdf5"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("dataset", o->dir, "Dataset directory")->required();
            app.add_option("-o,--out", o->out, "Output file (.npz, .csv, .hdf5) or folder (zarr, mcap, lerobot)")->required();
            app.add_option("--format", o->format, "npz, csv, zarr, robomimic, mcap or lerobot (default: from the name)");
            app.add_flag("--images", o->images, "zarr, robomimic: include the colour images");
            app.add_option("--clouds", o->clouds, "zarr, robomimic, mcap: include each frame's cloud as N points");
            app.add_option("--video-format", o->video_format, "lerobot: h264 or av1")->capture_default_str();
            app.add_option("--task", o->task, "Only episodes of this task");
            app.add_option("--split", o->split, "Only episodes of this split (see dq data split)");
            app.add_option("--part", o->part, "Part of the split: train or val")->capture_default_str();
            return [o] { return run_export(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
