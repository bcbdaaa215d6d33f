// trainers: the training configuration as typed sections (`dq train --config`, its YAML files
// in trainers/configs/ and --set overrides, resolved by resolve_train_config into JSON, which the
// run folder keeps as train_config.json). parse_train_config reads that JSON once, through one
// field table per section (core/config_table.h), so the trainer uses fields, not string
// look-ups; a missing key keeps the default below (the defaults are config "default"'s values,
// for runs saved before a key existed), an unknown key or a value of the wrong type is an
// error naming "config <section>.<key>".
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "policy/codec.h"

namespace dq::trainers {

struct DataSection {
  float voxel_size = 0.005f;                          // m
  std::vector<float> workspace_min = {0.15f, -0.45f, -0.02f}, workspace_max = {0.95f, 0.45f, 0.55f};
  float min_depth_m = 0.1f, max_depth_m = 3.0f;
  int stride = 1;
  int horizon = 20;
  std::string action_source = "command";  // command | state
  bool successful_only = true;
  double val_fraction = 0.1;
};

struct TrainSection {
  int epochs = 1000;
  int64_t batch_size = 240;
  double lr = 3e-4;
  std::vector<double> betas = {0.95, 0.999};
  double weight_decay = 1e-6;
  int64_t warmup_steps = 2000;
  double min_lr = 0;
  double grad_clip = 0;
  bool ema = false;
  double ema_decay = 0.999;
  int save_every = 50, val_every = 1;
  uint64_t seed = 233;
};

struct AugmentSection {
  bool enabled = true;
  double translation = 0.2, rotation_deg = 30;
  std::vector<double> translation_axes = {1, 1, 1}, rotation_axes = {1, 1, 1};
  double jitter_prob = 0.2;
  std::vector<double> jitter = {0.4, 0.4, 0.2, 0.1};
  double norm_margin = 0.2;
};

using DeploySection = policy::DeploySettings;  // lib/policy/codec.h: shared with deploy/

struct TrainConfig {
  std::string preset = "default";
  nlohmann::json policy = nlohmann::json::object();  // overrides of policy.json (PolicyConfig validates)
  DataSection data;
  TrainSection train;
  AugmentSection augment;
  DeploySection deploy;
};

// The resolved JSON -> typed sections, with the value checks the trainer relies on.
TrainConfig parse_train_config(const nlohmann::json& cfg, const std::string& where = "config");

}  // namespace dq::trainers
