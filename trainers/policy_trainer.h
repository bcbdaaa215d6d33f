// trainers: training the RISE policy (`dq train`).
//
// A run folder holds: train_config.json (the resolved configuration), provenance.json,
// run.json (what deploy needs: scheme, normalisation, cloud settings, the training data's
// cameras, run-time defaults, the weights' SHA-256, the quantizer copy in quant/; sealed:
// run_sha256 covers its content and the weights' hash, lib/core/run_seal.h),
// policy.safetensors + policy.json (the latest weights; EMA weights when EMA is on), loss.csv,
// loss.png and timing.csv, and checkpoints/epoch_NNNN/ with the full training state (weights,
// AdamW moments, EMA, epoch, step, loss history) and deploy.safetensors + run.json, which make
// the checkpoint deployable on its own. Every random draw derives from (seed, epoch, step, sample), so
// `--resume RUN` continues with exactly the loss curve of a run that never stopped.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "policy/policy.h"
#include "trainers/train_config.h"

namespace dq::trainers {

struct TrainOptions {
  std::string data, quant, out, resume;
  std::string config = "small";  // "small", "default", "sim", or a YAML file
  std::string hand = "code";
  std::string split, task;       // split name for train/val; task filter
  std::vector<std::string> overrides;  // section.key=value
  // Stop (after checkpointing) once this many epochs have run in this process, e.g. to fit a
  // batch job's time limit; --resume continues the same schedule. 0 = run to train.epochs.
  int stop_after_epochs = 0;
  // Time every op (forward and backward) and every stage of the steps on rank 0 and write
  // RUN/profile.md at the end (autograd/profile.h); costs a clock read per op.
  bool profile = false;
  // Called on the writing rank with each training batch as the network gets it (augmented,
  // voxelised) until it returns false (dq train --dump-clouds).
  std::function<bool(const policy::Batch& batch, int epoch)> on_batch;
};

// The built-in configuration files ("small", "default", "sim") as YAML text.
std::string builtin_config(const std::string& name);

// The resolved configuration (built-in or file, then overrides, then validated).
nlohmann::json resolve_train_config(const TrainOptions& opt);
// The policy a resolved training config builds for a scheme (preset + policy overrides +
// data.horizon; the number of codes is set by the trainer from the data).
policy::PolicyConfig policy_config(const TrainConfig& cfg, policy::HandScheme scheme);

struct TrainSummary {
  int epochs_run = 0;
  double first_loss = 0, last_loss = 0, last_val = 0;
  double samples_per_second = 0;
};

// Trains (or resumes) and writes the run folder. Throws dq::Error / dq::UsageError.
TrainSummary train_policy(const TrainOptions& opt);

}  // namespace dq::trainers
