// The Diffusion Policy replay buffer (diffusion_policy/common/replay_buffer.py; UMI, DP3 use the
// same): a zarr v2 directory store with every episode's frames concatenated in data/<key> and
// meta/episode_ends (the exclusive end frame of each episode), chunks compressed with Blosc lz4
// (Diffusion Policy's default compressor).
#include <blosc.h>

#include <algorithm>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/progress.h"
#include "exports/dataset_export.h"
#include "exports/internal/common.h"

namespace dq::exports {

namespace stdfs = std::filesystem;
using nlohmann::json;

namespace {

const json kCompressor = {{"id", "blosc"}, {"cname", "lz4"}, {"clevel", 5}, {"shuffle", 1}, {"blocksize", 0}};

void write_group(const stdfs::path& dir, const json& attrs = nullptr) {
  fs::make_dirs(dir);
  fs::atomic_write(dir / ".zgroup", json{{"zarr_format", 2}}.dump(), false);
  if (!attrs.is_null()) fs::atomic_write(dir / ".zattrs", attrs.dump(1), false);
}

// One array: shape, chunks of `chunk_rows` along the first axis (whole along the others).
class ZArray {
 public:
  ZArray(const stdfs::path& dir, const std::string& dtype, size_t typesize, std::vector<int64_t> shape, int64_t chunk_rows)
      : dir_(dir), typesize_(typesize), shape_(std::move(shape)), chunk_rows_(std::max<int64_t>(1, chunk_rows)) {
    fs::make_dirs(dir_);
    std::vector<int64_t> chunks = shape_;
    chunks[0] = chunk_rows_;
    row_bytes_ = typesize_;
    for (size_t d = 1; d < shape_.size(); ++d) row_bytes_ *= static_cast<size_t>(shape_[d]);
    json fill = dtype[1] == 'f' ? json(0.0) : json(0);
    fs::atomic_write(dir_ / ".zarray",
                     json{{"zarr_format", 2}, {"shape", shape_}, {"chunks", chunks}, {"dtype", dtype},
                          {"compressor", kCompressor}, {"fill_value", fill}, {"order", "C"}, {"filters", nullptr},
                          {"dimension_separator", "."}}
                         .dump(1),
                     false);
  }
  // Appends rows (row_bytes() each); full chunks are written as they fill.
  void append(const void* data, size_t bytes) {
    buf_.append(static_cast<const char*>(data), bytes);
    while (buf_.size() >= static_cast<size_t>(chunk_rows_) * row_bytes_) flush(static_cast<size_t>(chunk_rows_) * row_bytes_);
  }
  template <class T>
  void append(const std::vector<T>& v) {
    append(v.data(), v.size() * sizeof(T));
  }
  // Writes the last, partial chunk (zarr chunks are always full-size: padded with zeros).
  void close() {
    if (!buf_.empty()) flush(buf_.size());
    if (rows_ != shape_[0])
      throw Error(dir_.string(), fmt::format("internal: {} rows written, shape says {}", rows_, shape_[0]));
  }
  size_t row_bytes() const { return row_bytes_; }

 private:
  void flush(size_t bytes) {
    std::string chunk = buf_.substr(0, bytes);
    buf_.erase(0, bytes);
    rows_ += static_cast<int64_t>(bytes / row_bytes_);
    chunk.resize(static_cast<size_t>(chunk_rows_) * row_bytes_, '\0');
    std::string out(chunk.size() + BLOSC_MAX_OVERHEAD, '\0');
    const int n = blosc_compress_ctx(5, BLOSC_SHUFFLE, typesize_, chunk.size(), chunk.data(), out.data(), out.size(),
                                     "lz4", 0, 1);
    if (n <= 0) throw Error(dir_.string(), "Blosc could not compress a chunk");
    out.resize(static_cast<size_t>(n));
    std::string name = std::to_string(index_++);
    for (size_t d = 1; d < shape_.size(); ++d) name += ".0";
    fs::atomic_write(dir_ / name, out, false);
  }
  stdfs::path dir_;
  size_t typesize_, row_bytes_ = 0;
  std::vector<int64_t> shape_;
  int64_t chunk_rows_, rows_ = 0, index_ = 0;
  std::string buf_;
};

// Rows per chunk for about 1 MiB chunks.
int64_t rows_for(size_t row_bytes) { return std::max<int64_t>(1, static_cast<int64_t>((1u << 20) / std::max<size_t>(1, row_bytes))); }

}  // namespace

void export_zarr(const ExportOptions& o, const stdfs::path& out) {
  auto eps = internal::open_episodes(o.episodes, o.images);
  const auto& m0 = eps.front().meta();
  const int dof = m0.arm_dof;
  int64_t n = 0;
  std::vector<int64_t> ends;
  json names = json::array();
  for (const auto& ep : eps) {
    n += ep.num_frames();
    ends.push_back(n);
    names.push_back(ep.name());
  }
  if (n == 0) throw Error(o.dataset, "the episodes have no frames");
  internal::StagedDir staged(out);
  const stdfs::path root = staged.path();
  json cams = json::array();
  for (const auto& c : m0.cameras) cams.push_back(internal::camera_json(c));
  write_group(root, {{"dq", {{"source", o.dataset},
                             {"episodes", names},
                             {"task", m0.task},
                             {"control_rate_hz", m0.control_rate_hz},
                             {"hand_joint_names", episode::kHandJointNames},
                             {"state", "tcp x y z qw qx qy qz (m, base frame) + hand joints (rad)"},
                             {"action", "action_tcp x y z qw qx qy qz + action_hand (rad)"},
                             {"cameras", cams}}}});
  write_group(root / "data");
  write_group(root / "meta");
  {
    ZArray e(root / "meta" / "episode_ends", "<i8", 8, {static_cast<int64_t>(ends.size())}, static_cast<int64_t>(ends.size()));
    e.append(ends);
    e.close();
  }
  const stdfs::path data = root / "data";
  auto f8 = [&](const std::string& key, int64_t w) {
    return ZArray(data / key, "<f8", 8, {n, w}, rows_for(8 * static_cast<size_t>(w)));
  };
  ZArray state = f8("state", kStateDim), action = f8("action", kStateDim), tcp = f8("tcp", 7), joints = f8("joints", dof),
         hand = f8("hand", episode::kHandDof), atcp = f8("action_tcp", 7), ahand = f8("action_hand", episode::kHandDof);
  ZArray ts(data / "timestamp", "<f8", 8, {n}, rows_for(8));
  ZArray clutch(data / "clutch", "|u1", 1, {n}, rows_for(1));
  std::vector<ZArray> images;
  if (o.images)
    for (const auto& c : m0.cameras)
      if (c.has_color)
        images.emplace_back(data / ("camera_" + c.name), "|u1", 1, std::vector<int64_t>{n, c.height, c.width, 3}, 1);
  std::unique_ptr<ZArray> cloud;
  if (o.cloud_points > 0)
    cloud = std::make_unique<ZArray>(data / "point_cloud", "<f4", 4, std::vector<int64_t>{n, o.cloud_points, 6},
                                     rows_for(24 * static_cast<size_t>(o.cloud_points)));
  Progress prog("export zarr", n, "frames");
  for (const auto& ep : eps) {
    for (int64_t i = 0; i < ep.num_frames(); ++i) {
      const auto& f = ep.frame(i);
      std::vector<double> s(f.tcp.begin(), f.tcp.end()), a(f.action_tcp.begin(), f.action_tcp.end());
      s.insert(s.end(), f.hand.begin(), f.hand.end());
      a.insert(a.end(), f.action_hand.begin(), f.action_hand.end());
      state.append(s);
      action.append(a);
      tcp.append(f.tcp.data(), 7 * 8);
      joints.append(f.joints);
      hand.append(f.hand.data(), episode::kHandDof * 8);
      atcp.append(f.action_tcp.data(), 7 * 8);
      ahand.append(f.action_hand.data(), episode::kHandDof * 8);
      ts.append(&f.t, 8);
      clutch.append(&f.clutch, 1);
      size_t k = 0;
      for (size_t c = 0; c < m0.cameras.size(); ++c) {
        if (!o.images || !m0.cameras[c].has_color) continue;
        const std::string px = internal::rgb_bytes(ep.images(i, static_cast<int>(c)).color);
        if (px.size() != images[k].row_bytes())
          throw Error(ep.color_path(f.seq, static_cast<int>(c)).string(), "image size differs from the camera's");
        images[k++].append(px.data(), px.size());
      }
      if (cloud) cloud->append(fixed_size_cloud(ep, i, o.cloud, o.cloud_points));
      prog.advance();
    }
  }
  prog.finish();
  for (auto* a : {&state, &action, &tcp, &joints, &hand, &atcp, &ahand, &ts, &clutch}) a->close();
  for (auto& a : images) a.close();
  if (cloud) cloud->close();
  staged.commit();
}

}  // namespace dq::exports
