// policy: the policy's input/output contract, the one codec that training (trainers/) and
// deployment (deploy/) share — what the network's input features are, what each number of an
// action chunk means per hand scheme, and how actions are normalised and recovered.
//
// Observation: a voxel's features are its xyz (base frame, metres) and its rgb normalised with
// the ImageNet mean and std (RISE's point features): 6 floats per voxel (point_features()).
//
// Action step, as the network predicts it (normalised):
//   arm   kArmDim = 9: TCP xyz scaled to [-1, 1] by the training actions' min/max, then the 6-D
//         rotation (core/geometry.h: first two columns of the rotation matrix, column-major);
//   hand  raw / separate: the hand_dim joints (kHandDim = 6 for a dexterous hand, 1 for a
//         gripper's width), each scaled to [-1, 1] by its min/max;
//         code: 1 value, the re-indexed code's index scaled to [-1, 1] (quant/reindex.h);
//         classify: none (the code is a class; the network outputs K probabilities).
// Decoded step (deploy's ensembled vector, decoded_dim()): xyz in metres, the 6-D rotation, then
// the hand_dim joints in radians or gripper width in metres (raw / separate), the continuous code (code), or the K class
// probabilities (classify). Rounding a code to the nearest codebook entry happens at execution.
// Normalization is computed by the trainer from its data, stored in run.json and read back by
// deploy, so both ends scale with the same numbers.
//
// Action target (run.json action_source): what step h of the chunk observed at frame f is
// trained to be — `command`, the TCP commanded at frame f + h (action_tcp); `state`, the TCP
// measured at frame f + 1 + h (tcp: where the command of f + h took the arm) — clamped to the
// episode's last frame. The hand target is that frame's hand action in both. Training
// (trainers/policy_data.cc) and the replay evaluation (dq deploy --replay) read targets here.
#pragma once
#include <array>
#include <cstdint>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "data_formats/episode.h"
#include "policy/policy.h"

namespace dq::policy {

// kArmDim, kHandDim: policy/policy.h.
inline constexpr int kFeatureDim = 6;               // per voxel: xyz + normalised rgb
// ImageNet's per-channel colour mean and standard deviation (RISE's point features).
inline constexpr float kImageNetMean[3] = {0.485f, 0.456f, 0.406f};
inline constexpr float kImageNetStd[3] = {0.229f, 0.224f, 0.225f};

// Schemes whose hand target is a re-indexed code (classify, code).
bool uses_codes(HandScheme s);
// Width of the hand part of the training target per step: hand_dim (raw, separate; the hand's
// joints, PolicyConfig::hand_dim), 1 (code), 0 (classify).
int hand_target_dim(HandScheme s, int hand_dim);
// Training target per step: kArmDim + hand_target_dim(s, hand_dim).
int action_dim(HandScheme s, int hand_dim);
// Deploy's decoded (ensembled) vector per step: kArmDim + hand_dim / 1 / num_codes.
int decoded_dim(HandScheme s, int num_codes, int hand_dim);

enum class ActionTarget { kCommand, kState };
// "command" | "state"; anything else throws dq::Error(where, ...).
ActionTarget parse_action_target(const std::string& s, const std::string& where);
const char* action_target_name(ActionTarget t);
// The frame whose pose is step h's target for the observation of frame f (of nf frames).
inline int64_t action_target_frame(ActionTarget t, int64_t f, int64_t h, int64_t nf) {
  const int64_t k = t == ActionTarget::kCommand ? f + h : f + 1 + h;
  return k < nf - 1 ? k : nf - 1;
}
// That frame's target pose (x y z qw qx qy qz, base frame).
inline const std::array<double, 7>& action_target_pose(ActionTarget t, const episode::Frame& fr) {
  return t == ActionTarget::kCommand ? fr.action_tcp : fr.tcp;
}

// Normalisation statistics, computed from the training data and stored with the run.
struct Normalization {
  Eigen::Vector3d xyz_min, xyz_max;
  Eigen::VectorXd hand_min, hand_max;  // per hand action dimension (hand_dim())
  int hand_dim() const { return static_cast<int>(hand_min.size()); }
  int num_codes = 0;
  nlohmann::json to_json() const;
  // Throws dq::Error naming `where` on missing or wrongly sized fields.
  static Normalization from_json(const nlohmann::json& j, const std::string& where);
};

// Features of n voxels: out[6·i ..] = xyz, (rgb - kImageNetMean) / kImageNetStd. xyz / rgb
// are row-major, 3 floats per voxel; out holds 6·n floats. Allocates nothing.
void point_features(const float* xyz, const float* rgb, int64_t n, float* out);

// Inside field tables (core/config_table.h: run.json's RunManifest): the scheme and the target as
// their names, the normalisation in its own format.
nlohmann::json table_to_json(const HandScheme& h);
void table_from_json(const nlohmann::json& j, HandScheme& h, const std::string& where);
nlohmann::json table_to_json(const ActionTarget& t);
void table_from_json(const nlohmann::json& j, ActionTarget& t, const std::string& where);
nlohmann::json table_to_json(const Normalization& n);
void table_from_json(const nlohmann::json& j, Normalization& n, const std::string& where);

// One action step -> its normalised target (action_dim(scheme, n.hand_dim()) floats at *out).
// `hand` holds n.hand_dim() values (raw, separate; ignored otherwise); `code` the re-indexed code (code; ignored
// otherwise). Returns false when a normalised value falls outside [-1, 1] (beyond rounding).
bool encode_action(const Eigen::Vector3d& pos, const Eigen::Matrix3d& rot, const double* hand, int code,
                   const Normalization& n, HandScheme scheme, float* out);

// The network's prediction for batch element 0 -> decoded steps, horizon x decoded_dim(scheme,
// num_codes, n.hand_dim()) doubles at *out (row-major). Allocates nothing.
void decode_prediction(const Prediction& p, const Normalization& n, HandScheme scheme, int num_codes, int horizon,
                       double* out);

// The run-time settings a run recommends (its training config's `deploy:` section, recorded in
// run.json by the trainer); dq deploy / dq eval use them unless an option or the protocol says
// otherwise. One field table (core/config_table.h) for the config and run.json.
struct DeploySettings {
  std::string ensemble = "new";  // new | old | avg | act | hato
  int replan_every = 4;          // 1 .. horizon
  int inference_steps = 0;       // 0: the trained num_inference_steps
};
template <class F>
void fields(DeploySettings& d, F&& f) {
  f("ensemble", d.ensemble);
  f("replan_every", d.replan_every);
  f("inference_steps", d.inference_steps);
}

}  // namespace dq::policy
