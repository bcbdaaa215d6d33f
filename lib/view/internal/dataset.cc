// dq view: a dataset's episodes, one episode's low-dim series and annotations, a frame's cloud
// and false-colour depth.
#include <algorithm>
#include <cmath>
#include <cstring>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "data_formats/npy.h"
#include "perception/cloud.h"
#include "perception/voxel.h"
#include "view/internal/content.h"

namespace dq::view::internal {

using nlohmann::json;

namespace {
double round6(double v) { return std::isfinite(v) ? std::round(v * 1e6) / 1e6 : 0.0; }
}  // namespace

json episode_list(const episode::Dataset& ds) {
  json list = json::array();
  for (size_t i = 0; i < ds.episodes().size(); ++i) {
    const auto& e = ds.episodes()[i];
    list.push_back({{"index", i}, {"name", e.name}, {"task", e.task}, {"outcome", e.outcome}, {"source", e.source},
                    {"frames", e.frames}, {"duration", round6(e.duration)}, {"cameras", e.cameras}});
  }
  return list;
}

json episode_json(const episode::Episode& ep, const CloudSettings& cs) {
  const auto& m = ep.meta();
  json j;
  j["name"] = ep.name();
  j["task"] = m.task;
  j["operator"] = m.operator_name;
  j["source"] = m.source;
  j["control_rate_hz"] = m.control_rate_hz;
  j["outcome"] = ep.annotations().outcome;
  j["notes"] = ep.annotations().notes;
  j["closed"] = ep.closed();
  j["problems"] = ep.problems().size();
  json cams = json::array();
  for (const auto& c : m.cameras)
    cams.push_back({{"name", c.name}, {"model", c.model}, {"width", c.width}, {"height", c.height},
                    {"has_color", c.has_color}, {"has_depth", c.has_depth}});
  j["cameras"] = cams;
  json t = json::array(), tcp = json::array(), hand = json::array(), cmd = json::array(), mask = json::array();
  for (const auto& f : ep.frames()) {
    t.push_back(round6(f.t));
    tcp.push_back({round6(f.tcp[0]), round6(f.tcp[1]), round6(f.tcp[2])});
    json h = json::array(), a = json::array();
    for (int k = 0; k < episode::kHandDof; ++k) {
      h.push_back(round6(f.hand[k]));
      a.push_back(round6(f.action_hand[k]));
    }
    hand.push_back(h);
    cmd.push_back(a);
    mask.push_back(f.cam_mask);
  }
  j["t"] = t;
  j["tcp"] = tcp;
  j["hand"] = hand;
  j["action_hand"] = cmd;
  j["cam_mask"] = mask;
  j["hand_names"] = episode::kHandJointNames;
  // Derived hand codes (dq reindex: hand_code, the PC1-ordered code scaled to [-1, 1]; dq eval
  // --record: executed_code, the code the policy ran), when present and current.
  for (const char* name : {"hand_code", "executed_code"}) {
    j[name] = nullptr;
    if (!episode::has_derived(ep, name)) continue;
    try {
      auto v = npy::to_doubles(npy::parse(episode::read_derived(ep, name), name), name);
      for (auto& x : v) x = round6(x);
      j[name] = v;
    } catch (const Error&) {  // stale or unreadable: left out (dq data validate says why)
    }
  }
  json phases = json::array();
  for (const auto& p : ep.annotations().phases)
    phases.push_back({{"name", p.name}, {"success", p.success}, {"frame", p.frame}});
  j["phases"] = phases;
  j["workspace"] = {{"min", {cs.min[0], cs.min[1], cs.min[2]}}, {"max", {cs.max[0], cs.max[1], cs.max[2]}}};
  j["voxel_size"] = cs.voxel_size;
  return j;
}

std::string cloud_bytes(const episode::Episode& ep, int64_t frame, const CloudSettings& cs) {
  perception::Box box;
  box.min = {cs.min[0], cs.min[1], cs.min[2]};
  box.max = {cs.max[0], cs.max[1], cs.max[2]};
  perception::BackprojectOptions bo;
  bo.min_depth_m = cs.min_depth_m;
  bo.max_depth_m = cs.max_depth_m;
  const auto v = perception::voxelize(perception::episode_cloud(ep, frame, box, bo), cs.voxel_size);
  const uint32_t n = static_cast<uint32_t>(v.size());
  std::string out(4 + size_t{n} * 15, '\0');
  std::memcpy(out.data(), &n, 4);  // x86-64 and aarch64: little-endian
  auto* xyz = reinterpret_cast<float*>(out.data() + 4);
  auto* rgb = reinterpret_cast<uint8_t*>(out.data() + 4 + size_t{n} * 12);
  for (uint32_t i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) {
      std::memcpy(xyz + 3 * i + k, &v.xyz(i, k), 4);
      rgb[3 * i + k] = static_cast<uint8_t>(std::clamp(v.rgb(i, k), 0.0f, 1.0f) * 255.0f + 0.5f);
    }
  return out;
}

std::string depth_png(const episode::Episode& ep, int64_t frame, int cam) {
  const auto& f = ep.frame(frame);
  if (!(f.cam_mask >> cam & 1u) || !ep.meta().cameras[cam].has_depth) return "";
  const cv::Mat d = cv::imread(ep.depth_path(f.seq, cam).string(), cv::IMREAD_UNCHANGED);
  if (d.empty() || d.type() != CV_16UC1) throw Error(ep.depth_path(f.seq, cam).string(), "not a 16-bit depth image");
  // The valid readings' range stretched over the colour map (TURBO); no reading is black.
  double lo = 0, hi = 0;
  cv::minMaxLoc(d, nullptr, &hi);
  cv::Mat valid = d > 0;
  if (cv::countNonZero(valid) > 0) cv::minMaxLoc(d, &lo, nullptr, nullptr, nullptr, valid);
  cv::Mat g;
  const double span = std::max(1.0, hi - lo);
  d.convertTo(g, CV_8U, 255.0 / span, -lo * 255.0 / span);
  cv::Mat c;
  cv::applyColorMap(g, c, cv::COLORMAP_TURBO);
  c.setTo(cv::Scalar(0, 0, 0), ~valid);
  std::vector<uchar> png;
  cv::imencode(".png", c, png);
  return std::string(png.begin(), png.end());
}

}  // namespace dq::view::internal
