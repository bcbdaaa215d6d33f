#include "trainers/policy_data.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/geometry.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/progress.h"
#include "data_formats/npy.h"
#include "perception/voxel.h"
#include "quant/reindex.h"

namespace dq::trainers {

using nlohmann::json;
namespace stdfs = std::filesystem;

PolicyDataset PolicyDataset::open(const PolicyDataConfig& cfg) {
  if (cfg.horizon < 1) throw UsageError("horizon must be >= 1");
  if (cfg.action_source != "command" && cfg.action_source != "state")
    throw UsageError("action source must be 'command' or 'state'");
  auto ds = episode::Dataset::open(cfg.dataset);
  std::vector<std::string> names;
  if (!cfg.episodes.empty()) names = cfg.episodes;
  else if (!cfg.split.empty()) names = ds.split(cfg.split, cfg.part);
  else
    for (const auto& e : ds.episodes()) names.push_back(e.name);
  PolicyDataset out;
  out.cfg_ = cfg;
  out.target_ = policy::parse_action_target(cfg.action_source, "data.action_source");  // checked above
  Sha256 fp;
  Progress prog("clouds", static_cast<int64_t>(names.size()), "episodes");
  int64_t built = 0;
  for (const auto& name : names) {
    auto ep = episode::Episode::open(ds.dir() / name);
    prog.advance();
    if (!cfg.task.empty() && ep.meta().task != cfg.task) continue;
    if (cfg.successful_only && ep.annotations().outcome != "success") continue;
    if (ep.num_frames() < 2) continue;
    Ep e;
    e.name = name;
    e.frames = ep.frames();
    bool b = false;
    e.clouds = perception::load_or_build_clouds(ep, cfg.cloud, cfg.build_cache, &b);
    built += b;
    const bool gripper = ep.meta().hand == "gripper";
    if (!out.episodes_.empty() && gripper != out.gripper())
      throw Error(ep.dir().string(), fmt::format("a {} episode among {} ones: a dataset trains one kind of hand",
                                                 gripper ? "gripper" : "hand-joint", gripper ? "hand-joint" : "gripper"));
    if (gripper) {
      out.hand_dim_ = 1;
      if (uses_codes(cfg.hand))
        throw Error(ep.dir().string(), "a gripper episode (meta.json hand 'gripper') has no hand joints to quantize: "
                                       "train it with --hand raw or separate");
      const std::string name = "action_gripper";
      if (!episode::has_derived(ep, name))
        throw Error((ep.dir() / "derived" / (name + ".npy")).string(), "a gripper episode without its gripper action");
      e.gripper = npy::to_doubles(npy::parse(episode::read_derived(ep, name), name), name);
      if (static_cast<int64_t>(e.gripper.size()) != ep.num_frames())
        throw Error((ep.dir() / "derived" / (name + ".npy")).string(),
                    fmt::format("{} gripper actions for {} frames", e.gripper.size(), ep.num_frames()));
      for (double g : e.gripper)
        if (!std::isfinite(g)) throw Error((ep.dir() / "derived" / (name + ".npy")).string(), "non-finite gripper action");
    }
    if (uses_codes(cfg.hand)) {
      if (!episode::has_derived(ep, cfg.hand_label))
        throw Error((ep.dir() / "derived" / (cfg.hand_label + ".npy")).string(),
                    "no re-indexed hand codes: run 'dq reindex' on this dataset first (needed by --hand " +
                        std::string(policy::hand_scheme_name(cfg.hand)) + ")");
      auto arr = npy::parse(episode::read_derived(ep, cfg.hand_label), cfg.hand_label);
      auto v = npy::to_doubles(arr, cfg.hand_label);
      if (static_cast<int64_t>(v.size()) != ep.num_frames())
        throw Error((ep.dir() / "derived" / (cfg.hand_label + ".npy")).string(),
                    fmt::format("{} labels for {} frames", v.size(), ep.num_frames()));
      for (double x : v) {
        if (x < 0 || x != std::floor(x)) throw Error(cfg.hand_label, "hand labels must be non-negative code indices");
        e.codes.push_back(static_cast<int>(x));
        out.num_codes_ = std::max(out.num_codes_, static_cast<int>(x) + 1);
      }
      auto dj = json::parse(fs::read_file(ep.dir() / "derived" / (cfg.hand_label + ".json")));
      int k = dj.value("provenance", json::object()).value("num_states", 0);
      out.num_codes_ = std::max(out.num_codes_, k);
    }
    fp.update(name + "=" + ep.content_hash() + "\n");
    int ei = static_cast<int>(out.episodes_.size());
    for (int f = 0; f + 1 < ep.num_frames(); ++f) out.index_.push_back({ei, f});
    out.episodes_.push_back(std::move(e));
  }
  prog.finish();
  if (built) log::info("built the cloud cache of {} episodes", built);
  if (out.index_.empty())
    throw Error(cfg.dataset, "no training samples (check --task, --split, and that episodes are marked success)");
  out.fingerprint_ = fp.hex();
  return out;
}

Sample PolicyDataset::sample(size_t i) const {
  auto [ei, f] = index_.at(i);
  const Ep& e = episodes_[ei];
  const int H = cfg_.horizon;
  const int nf = static_cast<int>(e.frames.size());
  Sample s;
  s.cloud = e.clouds.frame(f);
  s.pos.resize(H, 3);
  s.rot.resize(H);
  s.hand.resize(H, hand_dim_);
  for (int h = 0; h < H; ++h) {
    // The target rule (policy/codec.h): command, the actions commanded at f, f+1, ...; state, the poses reached at f+1, f+2, ...
    const int k = static_cast<int>(policy::action_target_frame(target_, f, h, nf));
    const auto& fr = e.frames[k];
    const auto& pose = policy::action_target_pose(target_, fr);
    s.pos.row(h) << pose[0], pose[1], pose[2];
    s.rot[h] = geom::quat_to_matrix({pose[3], pose[4], pose[5], pose[6]});
    const double* ha = e.hand_action(k);
    for (int j = 0; j < hand_dim_; ++j) s.hand(h, j) = ha[j];
    if (!e.codes.empty()) s.code.push_back(e.codes[k]);
  }
  return s;
}

Normalization PolicyDataset::compute_normalization(double margin) const {
  Normalization n;
  n.xyz_min.setConstant(1e18);
  n.xyz_max.setConstant(-1e18);
  n.hand_min.setConstant(hand_dim_, 1e18);
  n.hand_max.setConstant(hand_dim_, -1e18);
  for (const auto& e : episodes_)
    for (size_t f = 0; f < e.frames.size(); ++f) {
      const auto& fr = e.frames[f];
      const auto& pose = policy::action_target_pose(target_, fr);
      for (int k = 0; k < 3; ++k) {
        n.xyz_min[k] = std::min(n.xyz_min[k], pose[k]);
        n.xyz_max[k] = std::max(n.xyz_max[k], pose[k]);
      }
      const double* ha = e.hand_action(static_cast<int>(f));
      for (int j = 0; j < hand_dim_; ++j) {
        n.hand_min[j] = std::min(n.hand_min[j], ha[j]);
        n.hand_max[j] = std::max(n.hand_max[j], ha[j]);
      }
    }
  n.xyz_min.array() -= margin;
  n.xyz_max.array() += margin;
  // A degenerate axis (no motion) gets a 1 cm range so normalisation stays finite.
  for (int k = 0; k < 3; ++k)
    if (n.xyz_max[k] - n.xyz_min[k] < 0.01) {
      double c = 0.5 * (n.xyz_max[k] + n.xyz_min[k]);
      n.xyz_min[k] = c - 0.005;
      n.xyz_max[k] = c + 0.005;
    }
  n.num_codes = num_codes_;
  return n;
}

int64_t PolicyDataset::max_cloud_size() const {
  int64_t m = 0;
  for (const auto& e : episodes_)
    for (int64_t i = 0; i < e.clouds.num_frames(); ++i) m = std::max(m, e.clouds.offsets[i + 1] - e.clouds.offsets[i]);
  return m;
}

namespace {

Eigen::Vector3f rgb_to_hsv(const Eigen::Vector3f& c) {
  float mx = c.maxCoeff(), mn = c.minCoeff(), d = mx - mn, h = 0;
  if (d > 1e-12f) {
    if (mx == c[0]) h = std::fmod((c[1] - c[2]) / d, 6.0f);
    else if (mx == c[1]) h = (c[2] - c[0]) / d + 2;
    else h = (c[0] - c[1]) / d + 4;
    h /= 6.0f;
    if (h < 0) h += 1;
  }
  return {h, mx > 0 ? d / mx : 0.0f, mx};
}

Eigen::Vector3f hsv_to_rgb(const Eigen::Vector3f& hsv) {
  float h = hsv[0] * 6, s = hsv[1], v = hsv[2];
  int i = static_cast<int>(std::floor(h)) % 6;
  float f = h - std::floor(h), p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (i < 0 ? i + 6 : i) {
    case 0: return {v, t, p};
    case 1: return {q, v, p};
    case 2: return {p, v, t};
    case 3: return {p, q, v};
    case 4: return {t, p, v};
    default: return {v, p, q};
  }
}

}  // namespace

void augment(Sample& s, const AugmentConfig& cfg, Rng& rng) {
  if (!cfg.enabled) return;
  // Rigid transform about the centroid: rotation Rz Ry Rx with angles in [-r, r], translation in [-t, t].
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  if (s.cloud.size() > 0) c = s.cloud.xyz.colwise().mean().transpose().cast<double>();
  const double r = cfg.rotation_deg * M_PI / 180;
  // (The six draws are made in the same order whatever the axis factors.)
  const double az = rng.uniform(-r, r) * cfg.rotation_axes[2], ay = rng.uniform(-r, r) * cfg.rotation_axes[1],
               ax = rng.uniform(-r, r) * cfg.rotation_axes[0];
  Eigen::Matrix3d R = (Eigen::AngleAxisd(az, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(ay, Eigen::Vector3d::UnitY()) *
                       Eigen::AngleAxisd(ax, Eigen::Vector3d::UnitX()))
                          .toRotationMatrix();
  const double tx = rng.uniform(-cfg.translation, cfg.translation), ty = rng.uniform(-cfg.translation, cfg.translation),
               tz = rng.uniform(-cfg.translation, cfg.translation);
  Eigen::Vector3d t(tx * cfg.translation_axes[0], ty * cfg.translation_axes[1], tz * cfg.translation_axes[2]);
  Eigen::Matrix3f Rf = R.cast<float>();
  Eigen::RowVector3f cf = c.transpose().cast<float>(), tf = t.transpose().cast<float>();
  s.cloud.xyz = ((s.cloud.xyz.rowwise() - cf) * Rf.transpose()).rowwise() + (cf + tf);
  for (int h = 0; h < s.pos.rows(); ++h) {
    s.pos.row(h) = (R * (s.pos.row(h).transpose() - c) + c + t).transpose();
    s.rot[h] = R * s.rot[h];
  }
  // Colour jitter (torchvision ColorJitter factors; fixed order brightness, contrast, saturation, hue).
  if (rng.uniform() < cfg.jitter_prob && s.cloud.size() > 0) {
    float b = static_cast<float>(rng.uniform(std::max(0.0, 1 - cfg.jitter[0]), 1 + cfg.jitter[0]));
    float ct = static_cast<float>(rng.uniform(std::max(0.0, 1 - cfg.jitter[1]), 1 + cfg.jitter[1]));
    float sat = static_cast<float>(rng.uniform(std::max(0.0, 1 - cfg.jitter[2]), 1 + cfg.jitter[2]));
    float hue = static_cast<float>(rng.uniform(-cfg.jitter[3], cfg.jitter[3]));
    auto& rgb = s.cloud.rgb;
    rgb = (rgb * b).cwiseMin(1.0f).cwiseMax(0.0f);
    Eigen::VectorXf grey = rgb.col(0) * 0.299f + rgb.col(1) * 0.587f + rgb.col(2) * 0.114f;
    float mean_grey = grey.mean();
    rgb = ((rgb.array() - mean_grey) * ct + mean_grey).matrix().cwiseMin(1.0f).cwiseMax(0.0f);
    grey = rgb.col(0) * 0.299f + rgb.col(1) * 0.587f + rgb.col(2) * 0.114f;
    for (int64_t i = 0; i < s.cloud.size(); ++i) {
      Eigen::Vector3f px = rgb.row(i).transpose();
      px = (px.array() - grey[i]) * sat + grey[i];
      px = px.cwiseMin(1.0f).cwiseMax(0.0f);
      Eigen::Vector3f hsv = rgb_to_hsv(px);
      hsv[0] = std::fmod(hsv[0] + hue + 1.0f, 1.0f);
      rgb.row(i) = hsv_to_rgb(hsv).transpose();
    }
  }
}

EncodedSample encode(const Sample& s, const Normalization& n, HandScheme scheme, float voxel_size, bool* out_of_range) {
  EncodedSample e;
  perception::VoxelCloud v = perception::voxelize(s.cloud, voxel_size);
  e.coords.assign(v.coords.data(), v.coords.data() + v.coords.size());
  e.feats.resize(v.size(), policy::kFeatureDim);
  policy::point_features(v.xyz.data(), v.rgb.data(), v.size(), e.feats.data());  // (row-major Points)
  const int H = static_cast<int>(s.pos.rows());
  e.action.resize(H, policy::action_dim(scheme, n.hand_dim()));
  if (s.hand.cols() != n.hand_dim()) throw Error(fmt::format("sample has {} hand values, the normalisation {}", s.hand.cols(), n.hand_dim()));
  if (uses_codes(scheme) && static_cast<int>(s.code.size()) != H) throw Error("sample has no hand codes");
  bool in_range = true;
  for (int h = 0; h < H; ++h) {
    in_range &= policy::encode_action(s.pos.row(h).transpose(), s.rot[h], s.hand.row(h).data(),
                                      uses_codes(scheme) ? s.code[h] : 0, n, scheme, e.action.row(h).data());
    if (uses_codes(scheme)) e.hand_class.push_back(s.code[h]);
  }
  if (out_of_range) *out_of_range = !in_range;
  return e;
}

}  // namespace dq::trainers
