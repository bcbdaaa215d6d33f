// trainers: the policy's training data. A sample is one observation frame of one episode:
// its voxelised cloud (merged cameras, base frame, from the episode's cloud cache) and the
// chunk of the next `horizon` actions, padded with the last action at the episode's end
// (RISE's padding). The arm action is the commanded TCP pose (or, with action_source "state",
// the measured pose of the following frames, as RISE trains); the hand part depends on the
// scheme: the 6 commanded joints (raw, separate) or the re-indexed hand-state code written by
// `dq reindex` (code, classify). A gripper dataset (meta.json hand "gripper", e.g. imported from
// RISE) has a 1-D hand action instead, its width (derived/action_gripper): raw and separate train
// it; the code schemes, which quantize hand joints, refuse it.
//
// The network's view of a sample (normalisation, point features, action layout per scheme) is
// policy/codec.h, the contract deploy decodes with; encode() applies it after voxelising.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "core/rng.h"
#include "data_formats/episode.h"
#include "perception/cache.h"
#include "policy/codec.h"

namespace dq::trainers {

// The schemes and the action contract are the policy's (policy/policy.h, policy/codec.h).
using policy::HandScheme;
using policy::Normalization;
using policy::uses_codes;

struct PolicyDataConfig {
  std::string dataset;
  std::string split, part = "train";  // split name (dq data split) and part; empty = all episodes
  std::vector<std::string> episodes;  // explicit episode names (overrides split)
  std::string task;                   // only this task; empty = all
  bool successful_only = true;        // leave out episodes not marked success
  perception::CloudConfig cloud;
  int horizon = 20;
  HandScheme hand = HandScheme::kCode;
  std::string hand_label = "hand_index";  // derived data holding the per-frame code index
  std::string action_source = "command";  // "command" (action_tcp) or "state" (next tcp)
  bool build_cache = true;
};

struct Sample {
  perception::PointCloud cloud;        // base frame, voxel means; rgb 0..1
  Eigen::Matrix<double, Eigen::Dynamic, 3> pos;  // horizon x 3
  std::vector<Eigen::Matrix3d> rot;              // horizon rotations
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> hand;  // horizon x hand_dim (raw schemes)
  std::vector<int> code;                         // horizon (code schemes)
};

struct AugmentConfig {
  bool enabled = false;
  double translation = 0.2;   // uniform in [-t, t] per axis (m)
  double rotation_deg = 30;   // uniform in [-r, r] per axis, about the cloud centroid
  // Per-axis factors of the ranges (x, y, z): e.g. translation_axes {1, 1, 0} shifts along the
  // table only, rotation_axes {0, 0, 1} turns about the vertical only.
  std::array<double, 3> translation_axes = {1, 1, 1}, rotation_axes = {1, 1, 1};
  double jitter_prob = 0.2;   // colour jitter (brightness, contrast, saturation, hue)
  std::array<double, 4> jitter = {0.4, 0.4, 0.2, 0.1};
};

// The network's view of a sample.
struct EncodedSample {
  std::vector<int32_t> coords;  // 3 per voxel (x, y, z), units of voxel_size
  Eigen::Matrix<float, Eigen::Dynamic, policy::kFeatureDim, Eigen::RowMajor> feats;  // xyz + normalised rgb
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> action;  // horizon x policy::action_dim
  std::vector<int> hand_class;  // horizon (classify)
};

class PolicyDataset {
 public:
  // Opens the episodes, builds/loads their cloud caches (progress shown), and checks the hand
  // labels for code schemes (refusing clearly without `dq reindex` output).
  static PolicyDataset open(const PolicyDataConfig& cfg);
  size_t size() const { return index_.size(); }
  size_t num_episodes() const { return episodes_.size(); }
  // Width of a frame's hand action: policy::kHandDim joints, or 1 for a gripper dataset.
  int hand_dim() const { return hand_dim_; }
  bool gripper() const { return hand_dim_ == 1; }
  Sample sample(size_t i) const;
  // Statistics over every sample's actions (and the codes' count).
  Normalization compute_normalization(double xyz_margin = 0.0) const;
  const PolicyDataConfig& config() const { return cfg_; }
  // Largest voxel count of any observation (for the token-cap range check).
  int64_t max_cloud_size() const;
  std::string fingerprint() const { return fingerprint_; }

 private:
  struct Ep {
    std::string name;
    std::vector<episode::Frame> frames;
    perception::EpisodeClouds clouds;
    std::vector<int> codes;  // per frame, code schemes
    std::vector<double> gripper;  // per frame, gripper datasets (derived/action_gripper)
    // Frame k's hand action (hand_dim() values).
    const double* hand_action(int k) const { return gripper.empty() ? frames[k].action_hand.data() : &gripper[k]; }
  };
  PolicyDataConfig cfg_;
  policy::ActionTarget target_ = policy::ActionTarget::kCommand;  // cfg_.action_source, parsed once
  std::vector<Ep> episodes_;
  std::vector<std::pair<int, int>> index_;  // (episode, frame)
  int num_codes_ = 0;
  int hand_dim_ = policy::kHandDim;
  std::string fingerprint_;
};

// Random rigid transform about the cloud centroid and colour jitter, applied to cloud and actions.
void augment(Sample& s, const AugmentConfig& cfg, Rng& rng);

// Voxelises (merging points that now share a voxel) and normalises. Warns once via the
// returned flag when actions fall outside the normalisation range.
EncodedSample encode(const Sample& s, const Normalization& n, HandScheme scheme, float voxel_size,
                     bool* out_of_range = nullptr);

}  // namespace dq::trainers
