// LeRobotDataset v2.1 (LeRobot's codebase_version "v2.1"; its own script converts to v3.0):
//   meta/info.json             fps, features (dtype, shape, names; per video its codec, pix_fmt),
//                              data_path / video_path templates, totals, splits
//   meta/episodes.jsonl        {episode_index, tasks, length} per episode
//   meta/tasks.jsonl           {task_index, task}
//   meta/episodes_stats.jsonl  per episode and feature: min, max, mean, std, count
//   data/chunk-000/episode_NNNNNN.parquet     one row per frame (our parquet writer)
//   videos/chunk-000/observation.images.<camera>/episode_NNNNNN.mp4   H.264 (or AV1), yuv420p
//   depth/chunk-000/observation.depth.<camera>/episode_NNNNNN/frame_NNNNNN.png   (dq's addition:
//                              LeRobot has no depth feature) 16-bit PNG in millimetres
// timestamp is frame_index / fps (LeRobot checks it to 1e-4 s); the measured time since the
// episode's start is observation.measured_time (float64). State and action are float32 as LeRobot
// stores them: tcp x y z qw qx qy qz + 6 hand joints (rad), action_tcp + action_hand. Camera
// intrinsics and extrinsics are in each video feature's info ("dq.camera").
#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/progress.h"
#include "exports/dataset_export.h"
#include "exports/internal/common.h"
#include "exports/parquet.h"

namespace dq::exports {

namespace stdfs = std::filesystem;
using nlohmann::json;

namespace {

// min, max, mean, std, count of rows x width values.
json stats(const std::vector<double>& v, int width) {
  const size_t n = width ? v.size() / static_cast<size_t>(width) : 0;
  std::vector<double> lo(width, INFINITY), hi(width, -INFINITY), sum(width, 0), sq(width, 0);
  for (size_t r = 0; r < n; ++r)
    for (int k = 0; k < width; ++k) {
      const double x = v[r * width + k];
      lo[k] = std::min(lo[k], x), hi[k] = std::max(hi[k], x), sum[k] += x, sq[k] += x * x;
    }
  std::vector<double> mean(width), sd(width);
  for (int k = 0; k < width; ++k) {
    mean[k] = n ? sum[k] / n : 0;
    sd[k] = n ? std::sqrt(std::max(0.0, sq[k] / n - mean[k] * mean[k])) : 0;
  }
  return {{"min", lo}, {"max", hi}, {"mean", mean}, {"std", sd}, {"count", json::array({n})}};
}

// The episode's frames as data/chunk-000/episode_NNNNNN.parquet (`index` numbers the frames across
// episodes and is counted on); returns the per-feature stats for episodes_stats.jsonl.
json write_episode_table(const episode::Episode& ep, size_t e, int64_t ti, double fps, int dof, int64_t& index,
                         const stdfs::path& root) {
  const int64_t n = ep.num_frames();
  std::vector<float> state, action, joints, ts;
  std::vector<double> measured, state_d, action_d;
  std::vector<int64_t> frame_index, episode_index, idx, task;
  for (int64_t i = 0; i < n; ++i) {
    const auto& f = ep.frame(i);
    for (double x : f.tcp) state.push_back(static_cast<float>(x));
    for (double x : f.hand) state.push_back(static_cast<float>(x));
    for (double x : f.action_tcp) action.push_back(static_cast<float>(x));
    for (double x : f.action_hand) action.push_back(static_cast<float>(x));
    for (double x : f.joints) joints.push_back(static_cast<float>(x));
    ts.push_back(static_cast<float>(static_cast<double>(i) / fps));
    measured.push_back(f.t - ep.frame(0).t);
    frame_index.push_back(i);
    episode_index.push_back(static_cast<int64_t>(e));
    idx.push_back(index++);
    task.push_back(ti);
  }
  state_d.assign(state.begin(), state.end());
  action_d.assign(action.begin(), action.end());
  ParquetWriter pq;
  pq.add_float_list("observation.state", state, kStateDim);
  pq.add_float_list("action", action, kStateDim);
  pq.add_float_list("observation.joints", joints, dof);
  pq.add_float("timestamp", ts);
  pq.add_double("observation.measured_time", measured);
  pq.add_int64("frame_index", frame_index);
  pq.add_int64("episode_index", episode_index);
  pq.add_int64("index", idx);
  pq.add_int64("task_index", task);
  pq.write(root / "data" / "chunk-000" / fmt::format("episode_{:06d}.parquet", e));
  json st = {{"observation.state", stats(state_d, kStateDim)},
             {"action", stats(action_d, kStateDim)},
             {"observation.joints", stats(std::vector<double>(joints.begin(), joints.end()), dof)},
             {"timestamp", stats(std::vector<double>(ts.begin(), ts.end()), 1)},
             {"observation.measured_time", stats(measured, 1)},
             {"frame_index", stats(std::vector<double>(frame_index.begin(), frame_index.end()), 1)},
             {"episode_index", stats(std::vector<double>(episode_index.begin(), episode_index.end()), 1)},
             {"index", stats(std::vector<double>(idx.begin(), idx.end()), 1)},
             {"task_index", stats(std::vector<double>(task.begin(), task.end()), 1)}};
  return st;
}

// Camera c's colour frames as videos/chunk-000/<key>/episode_NNNNNN.mp4 (frames without its image
// repeat its last one) and its video feature's info in video_info[key]; returns its image stats.
json write_color_video(const episode::Episode& ep, size_t c, const episode::CameraInfo& cam, const std::string& key,
                       size_t e, double fps, VideoCodec codec, const stdfs::path& root, json& video_info) {
  const int64_t n = ep.num_frames();
  const stdfs::path dir = root / "videos" / "chunk-000" / key;
  fs::make_dirs(dir);
  VideoWriter w(dir / fmt::format("episode_{:06d}", e), fps, codec);
  cv::Mat last;
  double sum[3] = {0, 0, 0}, sq[3] = {0, 0, 0}, lo[3] = {1, 1, 1}, hi[3] = {0, 0, 0};
  double count = 0;
  for (int64_t i = 0; i < n; ++i) {
    if (ep.frame(i).cam_mask >> c & 1) last = ep.images(i, static_cast<int>(c)).color;
    if (last.empty()) last = cv::Mat::zeros(cam.height, cam.width, CV_8UC3);
    w.write(last);
    for (int y = 0; y < last.rows; y += 4)
      for (int x = 0; x < last.cols; x += 4) {
        const cv::Vec3b& p = last.at<cv::Vec3b>(y, x);
        for (int k = 0; k < 3; ++k) {  // RGB order
          const double v = p[2 - k] / 255.0;
          sum[k] += v, sq[k] += v * v, lo[k] = std::min(lo[k], v), hi[k] = std::max(hi[k], v);
        }
        count += 1;
      }
  }
  const stdfs::path file = w.finish();
  const Mp4Info info = probe_mp4(file);
  json mean, sd, mn, mx;
  for (int k = 0; k < 3; ++k) {
    const double mu = count ? sum[k] / count : 0;
    const double sdk = count ? std::sqrt(std::max(0.0, sq[k] / count - mu * mu)) : 0;
    mean.push_back(json::array({json::array({mu})}));  // LeRobot's image stats: shape (3, 1, 1)
    sd.push_back(json::array({json::array({sdk})}));
    mn.push_back(json::array({json::array({lo[k]})}));
    mx.push_back(json::array({json::array({hi[k]})}));
  }
  video_info[key] = {{"video.fps", fps},
                     {"video.height", cam.height},
                     {"video.width", cam.width},
                     {"video.channels", 3},
                     {"video.codec", codec == VideoCodec::h264 ? "h264" : "av1"},
                     {"video.pix_fmt", info.pix_fmt},
                     {"video.is_depth_map", false},
                     {"has_audio", false},
                     {"dq.camera", internal::camera_json(cam)}};
  if (info.width != cam.width || info.height != cam.height)
    video_info[key]["dq.padded_to"] = {info.width, info.height};  // odd sizes padded for 4:2:0
  return {{"min", mn}, {"max", mx}, {"mean", mean}, {"std", sd}, {"count", json::array({static_cast<int64_t>(count)})}};
}

// Camera c's depth images as 16-bit PNGs in millimetres, one per frame that has one.
void write_depth_frames(const episode::Episode& ep, size_t c, const episode::CameraInfo& cam, size_t e,
                        const stdfs::path& root) {
  const int64_t n = ep.num_frames();
  const stdfs::path dir = root / "depth" / "chunk-000" / ("observation.depth." + cam.name) / fmt::format("episode_{:06d}", e);
  fs::make_dirs(dir);
  for (int64_t i = 0; i < n; ++i) {
    if (!(ep.frame(i).cam_mask >> c & 1)) continue;
    cv::Mat d = ep.images(i, static_cast<int>(c)).depth, mm;
    if (d.empty()) continue;
    d.convertTo(mm, CV_16U, cam.depth_scale * 1000.0);
    const std::string p = (dir / fmt::format("frame_{:06d}.png", i)).string();
    if (!cv::imwrite(p, mm)) throw Error(p, "could not write the depth image");
  }
}

// meta/info.json: the features (state, action, joints, times, indices, one video per colour
// camera), the totals and the path templates.
json lerobot_info(const ExportOptions& o, const episode::Meta& m0, size_t episodes, int64_t frames, size_t tasks,
                  double fps, int dof, const json& names_state, json& video_info) {
  json scalar = {{"dtype", "int64"}, {"shape", json::array({1})}, {"names", nullptr}};
  json features = {
      {"observation.state", {{"dtype", "float32"}, {"shape", json::array({kStateDim})}, {"names", names_state}}},
      {"action", {{"dtype", "float32"}, {"shape", json::array({kStateDim})}, {"names", names_state}}},
      {"observation.joints", {{"dtype", "float32"}, {"shape", json::array({dof})}, {"names", nullptr}}},
      {"timestamp", {{"dtype", "float32"}, {"shape", json::array({1})}, {"names", nullptr}}},
      {"observation.measured_time", {{"dtype", "float64"}, {"shape", json::array({1})}, {"names", nullptr}}},
      {"frame_index", scalar},
      {"episode_index", scalar},
      {"index", scalar},
      {"task_index", scalar}};
  int64_t videos = 0;
  for (const auto& cam : m0.cameras)
    if (cam.has_color) {
      const std::string key = "observation.images." + cam.name;
      features[key] = {{"dtype", "video"},
                       {"shape", {cam.height, cam.width, 3}},
                       {"names", {"height", "width", "channels"}},
                       {"info", video_info[key]}};
      ++videos;
    }
  const json info = {{"codebase_version", "v2.1"},
                     {"robot_type", m0.robot + "+" + m0.hand},
                     {"total_episodes", episodes},
                     {"total_frames", frames},
                     {"total_tasks", tasks},
                     {"total_videos", videos * static_cast<int64_t>(episodes)},
                     {"total_chunks", 1},
                     {"chunks_size", 1000},
                     {"fps", fps},
                     {"splits", {{"train", fmt::format("0:{}", episodes)}}},
                     {"data_path", "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"},
                     {"video_path", "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"},
                     {"features", features},
                     {"dq", {{"source", o.dataset}, {"depth_path", "depth/chunk-{episode_chunk:03d}/observation.depth.{camera}/episode_{episode_index:06d}/frame_{frame_index:06d}.png"}, {"depth_unit", "mm"}}}};
  return info;
}

}  // namespace

void export_lerobot(const ExportOptions& o, const stdfs::path& out) {
  if (o.video == VideoCodec::png) throw UsageError("LeRobot needs videos: --video-format h264 or av1");
  auto eps = internal::open_episodes(o.episodes, true);
  if (eps.size() > 1000) throw Error(o.dataset, "more than 1000 episodes: LeRobot's chunks are not written (export fewer)");
  const auto& m0 = eps.front().meta();
  const double fps = m0.control_rate_hz;
  const int dof = m0.arm_dof;
  internal::StagedDir staged(out);
  const stdfs::path root = staged.path();
  fs::make_dirs(root / "meta");
  fs::make_dirs(root / "data" / "chunk-000");
  std::vector<std::string> tasks;
  auto task_index = [&](const std::string& t) {
    for (size_t i = 0; i < tasks.size(); ++i)
      if (tasks[i] == t) return static_cast<int64_t>(i);
    tasks.push_back(t);
    return static_cast<int64_t>(tasks.size() - 1);
  };
  json names_state = json::array();
  for (const char* k : {"x", "y", "z", "qw", "qx", "qy", "qz"}) names_state.push_back(k);
  for (const char* h : episode::kHandJointNames) names_state.push_back(h);
  std::string episodes_jsonl, stats_jsonl;
  json video_info = json::object();
  int64_t index = 0;
  Progress prog("export lerobot", static_cast<int64_t>(eps.size()), "episodes");
  for (size_t e = 0; e < eps.size(); ++e) {
    const auto& ep = eps[e];
    const int64_t n = ep.num_frames();
    const int64_t ti = task_index(ep.meta().task);
    json st = write_episode_table(ep, e, ti, fps, dof, index, root);
    // Videos (and depth) per camera; frames without a camera's image repeat its last one.
    for (size_t c = 0; c < m0.cameras.size(); ++c) {
      const auto& cam = m0.cameras[c];
      const std::string key = "observation.images." + cam.name;
      if (cam.has_color) st[key] = write_color_video(ep, c, cam, key, e, fps, o.video, root, video_info);
      if (cam.has_depth) write_depth_frames(ep, c, cam, e, root);
    }
    episodes_jsonl += json{{"episode_index", e}, {"tasks", json::array({ep.meta().task})}, {"length", n}}.dump() + "\n";
    stats_jsonl += json{{"episode_index", e}, {"stats", st}}.dump() + "\n";
    prog.advance();
  }
  prog.finish();
  std::string tasks_jsonl;
  for (size_t i = 0; i < tasks.size(); ++i) tasks_jsonl += json{{"task_index", i}, {"task", tasks[i]}}.dump() + "\n";
  const json info = lerobot_info(o, m0, eps.size(), index, tasks.size(), fps, dof, names_state, video_info);
  fs::atomic_write(root / "meta" / "info.json", info.dump(4) + "\n", false);
  fs::atomic_write(root / "meta" / "episodes.jsonl", episodes_jsonl, false);
  fs::atomic_write(root / "meta" / "tasks.jsonl", tasks_jsonl, false);
  fs::atomic_write(root / "meta" / "episodes_stats.jsonl", stats_jsonl, false);
  staged.commit();
}

}  // namespace dq::exports
