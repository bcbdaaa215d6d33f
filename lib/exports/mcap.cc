// MCAP (mcap.dev/spec): one file per episode, JSON-encoded messages with JSON schemas, named as
// Foxglove's well-known schemas so that Foxglove (and Rerun, which reads MCAP) show them:
//   /tf                       foxglove.FrameTransform: base -> tcp (every frame), base -> <camera>
//   /tcp, /action_tcp         foxglove.PoseInFrame (base frame; measured and commanded)
//   /hand                     dq.HandJoints: the 6 joints (rad), measured and commanded
//   /hand_code                dq.HandCode: the frame's hand code (dq reindex labels, or the code a
//                             policy executed in a recorded rollout), when the episode has one
//   /camera/<name>/image      foxglove.CompressedImage: the stored PNG, byte for byte
//   /camera/<name>/calibration foxglove.CameraCalibration (K, D, P; frame <name>)
//   /cloud                    foxglove.PointCloud (with --clouds N: x y z float32, r g b uint8)
// Layout: magic, Header, Schemas, Channels, Messages (log_time = the frame's wall time, ns),
// DataEnd (CRC-32 of everything before it), a summary (Schemas, Channels, Statistics) with its
// Summary Offsets, Footer (summary CRC), magic. No chunks: readers stream it.
#include <zlib.h>

#include <algorithm>

#include <cmath>
#include <fstream>
#include <map>

#include <Eigen/Geometry>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/progress.h"
#include "data_formats/npy.h"
#include "exports/dataset_export.h"
#include "exports/internal/common.h"

namespace dq::exports {

namespace stdfs = std::filesystem;
using internal::put;
using nlohmann::json;

namespace {

std::string base64(const std::string& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = uint8_t(in[i]) << 16 | uint8_t(in[i + 1]) << 8 | uint8_t(in[i + 2]);
    out += {t[v >> 18], t[(v >> 12) & 63], t[(v >> 6) & 63], t[v & 63]};
  }
  if (i + 1 == in.size()) {
    const uint32_t v = uint8_t(in[i]) << 16;
    out += {t[v >> 18], t[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == in.size()) {
    const uint32_t v = uint8_t(in[i]) << 16 | uint8_t(in[i + 1]) << 8;
    out += {t[v >> 18], t[(v >> 12) & 63], t[(v >> 6) & 63], '='};
  }
  return out;
}

void put_str(std::string& s, const std::string& v) {
  put(s, static_cast<uint32_t>(v.size()));
  s += v;
}

const json kTime = {{"type", "object"}, {"properties", {{"sec", {{"type", "integer"}}}, {"nsec", {{"type", "integer"}}}}}};
json vec3() { return {{"type", "object"}, {"properties", {{"x", {{"type", "number"}}}, {"y", {{"type", "number"}}}, {"z", {{"type", "number"}}}}}}; }
json quat() {
  return {{"type", "object"},
          {"properties", {{"x", {{"type", "number"}}}, {"y", {{"type", "number"}}}, {"z", {{"type", "number"}}}, {"w", {{"type", "number"}}}}}};
}
json pose() { return {{"type", "object"}, {"properties", {{"position", vec3()}, {"orientation", quat()}}}}; }
json obj(const json& props) { return {{"type", "object"}, {"properties", props}}; }
const json kNumbers = {{"type", "array"}, {"items", {{"type", "number"}}}};
const json kBytes = {{"type", "string"}, {"contentEncoding", "base64"}};

// The schemas this export writes, by name.
const std::map<std::string, json>& schemas() {
  static const std::map<std::string, json> s = {
      {"foxglove.FrameTransform", obj({{"timestamp", kTime}, {"parent_frame_id", {{"type", "string"}}},
                                       {"child_frame_id", {{"type", "string"}}}, {"translation", vec3()}, {"rotation", quat()}})},
      {"foxglove.PoseInFrame", obj({{"timestamp", kTime}, {"frame_id", {{"type", "string"}}}, {"pose", pose()}})},
      {"foxglove.CompressedImage",
       obj({{"timestamp", kTime}, {"frame_id", {{"type", "string"}}}, {"data", kBytes}, {"format", {{"type", "string"}}}})},
      {"foxglove.CameraCalibration",
       obj({{"timestamp", kTime}, {"frame_id", {{"type", "string"}}}, {"width", {{"type", "integer"}}},
            {"height", {{"type", "integer"}}}, {"distortion_model", {{"type", "string"}}}, {"D", kNumbers}, {"K", kNumbers},
            {"R", kNumbers}, {"P", kNumbers}})},
      {"foxglove.PointCloud",
       obj({{"timestamp", kTime}, {"frame_id", {{"type", "string"}}}, {"pose", pose()}, {"point_stride", {{"type", "integer"}}},
            {"fields", {{"type", "array"},
                        {"items", obj({{"name", {{"type", "string"}}}, {"offset", {{"type", "integer"}}}, {"type", {{"type", "integer"}}}})}}},
            {"data", kBytes}})},
      {"dq.HandJoints", obj({{"timestamp", kTime}, {"name", {{"type", "array"}, {"items", {{"type", "string"}}}}},
                             {"position", kNumbers}, {"command", kNumbers}})},
      {"dq.HandCode", obj({{"timestamp", kTime}, {"code", {{"type", "integer"}}}, {"source", {{"type", "string"}}}})},
  };
  return s;
}

class McapFile {
 public:
  explicit McapFile(const stdfs::path& path) : path_(path), out_(path, std::ios::binary | std::ios::trunc) {
    if (!out_) throw Error(path.string(), "cannot create the MCAP file");
    raw(std::string("\x89MCAP0\r\n", 8));
    std::string h;
    put_str(h, "");  // profile: none (JSON messages)
    put_str(h, "dq");
    record(0x01, h);
  }
  uint16_t channel(const std::string& topic, const std::string& schema_name) {
    auto it = schema_ids_.find(schema_name);
    if (it == schema_ids_.end()) {
      const uint16_t id = static_cast<uint16_t>(schema_ids_.size() + 1);
      std::string s;
      put(s, id);
      put_str(s, schema_name);
      put_str(s, "jsonschema");
      put_str(s, schemas().at(schema_name).dump());
      schema_records_ += frame(0x03, s);
      raw(frame(0x03, s));
      it = schema_ids_.emplace(schema_name, id).first;
    }
    const uint16_t id = static_cast<uint16_t>(counts_.size() + 1);
    std::string c;
    put(c, id);
    put(c, it->second);
    put_str(c, topic);
    put_str(c, "json");
    put(c, uint32_t(0));  // metadata: empty map
    channel_records_ += frame(0x04, c);
    raw(frame(0x04, c));
    counts_.push_back(0);
    return id;
  }
  void message(uint16_t channel, uint64_t log_time_ns, const json& msg) {
    std::string m;
    put(m, channel);
    put(m, static_cast<uint32_t>(counts_[channel - 1]));
    put(m, log_time_ns);
    put(m, log_time_ns);
    m += msg.dump();
    record(0x05, m);
    ++counts_[channel - 1];
    ++messages_;
    t_min_ = std::min(t_min_, log_time_ns);
    t_max_ = std::max(t_max_, log_time_ns);
  }
  void close() {
    std::string de;
    put(de, crc_);  // CRC-32 of every byte before the DataEnd record
    record(0x0F, de);
    const uint64_t summary_start = pos_;
    summary_crc_ = 0;
    in_summary_ = true;
    std::string stats;
    put(stats, messages_);
    put(stats, static_cast<uint16_t>(schema_ids_.size()));
    put(stats, static_cast<uint32_t>(counts_.size()));
    put(stats, uint32_t(0));  // attachments
    put(stats, uint32_t(0));  // metadata
    put(stats, uint32_t(0));  // chunks
    put(stats, messages_ ? t_min_ : uint64_t(0));
    put(stats, t_max_);
    std::string per;
    for (size_t c = 0; c < counts_.size(); ++c) {
      put(per, static_cast<uint16_t>(c + 1));
      put(per, counts_[c]);
    }
    put(stats, static_cast<uint32_t>(per.size()));
    stats += per;
    struct Group { uint8_t op; uint64_t start, length; };
    std::vector<Group> groups;
    auto group = [&](uint8_t op, const std::string& bytes) {
      if (bytes.empty()) return;
      groups.push_back({op, pos_, bytes.size()});
      raw(bytes);
    };
    group(0x03, schema_records_);
    group(0x04, channel_records_);
    group(0x0B, frame(0x0B, stats));
    const uint64_t offsets_start = pos_;
    for (const auto& g : groups) {
      std::string so;
      put(so, g.op);
      put(so, g.start);
      put(so, g.length);
      record(0x0E, so);
    }
    std::string footer;
    footer += char(0x02);
    put(footer, uint64_t(20));
    put(footer, summary_start);
    put(footer, offsets_start);
    raw(footer);
    std::string crc;
    put(crc, summary_crc_);  // CRC-32 from the summary's start through the footer's offsets
    raw(crc);
    raw(std::string("\x89MCAP0\r\n", 8));
    out_.close();
    if (!out_) throw Error(path_.string(), "could not write the MCAP file");
  }
  uint64_t messages() const { return messages_; }

 private:
  static std::string frame(uint8_t op, const std::string& content) {
    std::string r(1, static_cast<char>(op));
    put(r, static_cast<uint64_t>(content.size()));
    return r + content;
  }
  void record(uint8_t op, const std::string& content) { raw(frame(op, content)); }
  void raw(const std::string& b) {
    out_.write(b.data(), static_cast<std::streamsize>(b.size()));
    const auto* p = reinterpret_cast<const Bytef*>(b.data());
    crc_ = static_cast<uint32_t>(crc32(crc_, p, static_cast<uInt>(b.size())));
    if (in_summary_) summary_crc_ = static_cast<uint32_t>(crc32(summary_crc_, p, static_cast<uInt>(b.size())));
    pos_ += b.size();
  }
  stdfs::path path_;
  std::ofstream out_;
  uint32_t crc_ = 0, summary_crc_ = 0;
  bool in_summary_ = false;
  uint64_t pos_ = 0, messages_ = 0, t_min_ = UINT64_MAX, t_max_ = 0;
  std::map<std::string, uint16_t> schema_ids_;
  std::vector<uint64_t> counts_;
  std::string schema_records_, channel_records_;
};

json stamp(uint64_t ns) { return {{"sec", ns / 1000000000ull}, {"nsec", ns % 1000000000ull}}; }
json pose_json(const std::array<double, 7>& p) {
  return {{"position", {{"x", p[0]}, {"y", p[1]}, {"z", p[2]}}}, {"orientation", {{"x", p[4]}, {"y", p[5]}, {"z", p[6]}, {"w", p[3]}}}};
}

}  // namespace

void export_mcap(const ExportOptions& o, const stdfs::path& out) {
  auto eps = internal::open_episodes(o.episodes, false);
  internal::StagedDir staged(out);
  Progress prog("export mcap", static_cast<int64_t>(eps.size()), "episodes");
  for (const auto& ep : eps) {
    const auto& m = ep.meta();
    McapFile f(staged.path() / (ep.name() + ".mcap"));
    const uint16_t tf = f.channel("/tf", "foxglove.FrameTransform"), tcp = f.channel("/tcp", "foxglove.PoseInFrame"),
                   atcp = f.channel("/action_tcp", "foxglove.PoseInFrame"), hand = f.channel("/hand", "dq.HandJoints");
    std::vector<double> codes;
    std::string code_source;
    for (const char* name : {"executed_code", "hand_index"})
      if (codes.empty() && episode::has_derived(ep, name)) {
        codes = npy::to_doubles(npy::parse(episode::read_derived(ep, name), name), name);
        code_source = name;
      }
    const uint16_t code = codes.empty() ? 0 : f.channel("/hand_code", "dq.HandCode");
    std::vector<uint16_t> img, cal;
    for (const auto& c : m.cameras) {
      img.push_back(c.has_color ? f.channel("/camera/" + c.name + "/image", "foxglove.CompressedImage") : 0);
      cal.push_back(f.channel("/camera/" + c.name + "/calibration", "foxglove.CameraCalibration"));
    }
    const uint16_t cloud = o.cloud_points > 0 ? f.channel("/cloud", "foxglove.PointCloud") : 0;
    const json names = episode::kHandJointNames;
    for (int64_t i = 0; i < ep.num_frames(); ++i) {
      const auto& fr = ep.frame(i);
      const uint64_t ns = static_cast<uint64_t>(std::llround((m.start_time_unix + fr.t) * 1e9));
      const json ts = stamp(ns);
      f.message(tf, ns, {{"timestamp", ts}, {"parent_frame_id", "base"}, {"child_frame_id", "tcp"},
                         {"translation", pose_json(fr.tcp)["position"]}, {"rotation", pose_json(fr.tcp)["orientation"]}});
      f.message(tcp, ns, {{"timestamp", ts}, {"frame_id", "base"}, {"pose", pose_json(fr.tcp)}});
      f.message(atcp, ns, {{"timestamp", ts}, {"frame_id", "base"}, {"pose", pose_json(fr.action_tcp)}});
      f.message(hand, ns, {{"timestamp", ts}, {"name", names}, {"position", fr.hand}, {"command", fr.action_hand}});
      if (code && static_cast<size_t>(i) < codes.size())
        f.message(code, ns, {{"timestamp", ts}, {"code", static_cast<int64_t>(codes[i])}, {"source", code_source}});
      for (size_t c = 0; c < m.cameras.size(); ++c) {
        const auto& cam = m.cameras[c];
        {  // camera poses and calibrations with every frame: a viewer that seeks anywhere has them
          const auto& T = cam.base_T_cam;
          const Eigen::Matrix3d R = (Eigen::Matrix3d() << T[0], T[1], T[2], T[4], T[5], T[6], T[8], T[9], T[10]).finished();
          const Eigen::Quaterniond q(R);
          f.message(tf, ns, {{"timestamp", ts}, {"parent_frame_id", "base"}, {"child_frame_id", cam.name},
                             {"translation", {{"x", T[3]}, {"y", T[7]}, {"z", T[11]}}},
                             {"rotation", {{"x", q.x()}, {"y", q.y()}, {"z", q.z()}, {"w", q.w()}}}});
          const auto& K = cam.K;
          std::vector<double> D = cam.distortion;
          f.message(cal[c], ns, {{"timestamp", ts}, {"frame_id", cam.name}, {"width", cam.width}, {"height", cam.height},
                                 {"distortion_model", "plumb_bob"}, {"D", D}, {"K", K},
                                 {"R", {1, 0, 0, 0, 1, 0, 0, 0, 1}},
                                 {"P", {K[0], K[1], K[2], 0, K[3], K[4], K[5], 0, K[6], K[7], K[8], 0}}});
        }
        if (img[c] && (fr.cam_mask >> c & 1)) {
          const stdfs::path png = ep.color_path(fr.seq, static_cast<int>(c));
          f.message(img[c], ns, {{"timestamp", ts}, {"frame_id", cam.name}, {"format", "png"}, {"data", base64(fs::read_file(png))}});
        }
      }
      if (cloud) {
        const auto pts = fixed_size_cloud(ep, i, o.cloud, o.cloud_points);
        std::string b;
        for (int j = 0; j < o.cloud_points; ++j) {
          for (int k = 0; k < 3; ++k) put(b, pts[6 * j + k]);
          for (int k = 0; k < 3; ++k) b += static_cast<char>(std::lround(std::clamp(pts[6 * j + 3 + k], 0.f, 1.f) * 255));
        }
        f.message(cloud, ns, {{"timestamp", ts}, {"frame_id", "base"},
                              {"pose", {{"position", {{"x", 0}, {"y", 0}, {"z", 0}}}, {"orientation", {{"x", 0}, {"y", 0}, {"z", 0}, {"w", 1}}}}},
                              {"point_stride", 15},
                              {"fields", {{{"name", "x"}, {"offset", 0}, {"type", 7}}, {{"name", "y"}, {"offset", 4}, {"type", 7}},
                                          {{"name", "z"}, {"offset", 8}, {"type", 7}}, {{"name", "red"}, {"offset", 12}, {"type", 1}},
                                          {{"name", "green"}, {"offset", 13}, {"type", 1}}, {{"name", "blue"}, {"offset", 14}, {"type", 1}}}},
                              {"data", base64(b)}});
      }
    }
    f.close();
    prog.advance();
  }
  prog.finish();
  staged.commit();
}

}  // namespace dq::exports
