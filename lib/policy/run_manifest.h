// policy: the run manifest, RUN/run.json — what `dq train` records about a policy run and what
// deploy, eval and export need to run it: the hand scheme, the normalisation, the cloud the
// encoder was trained on, the training data's cameras, the horizon, what the arm actions are
// (codec.h's action target), the quantizer it decodes codes with, the run's deploy defaults,
// and the weights with their hash. One field table (core/config_table.h) reads and writes it:
// training writes it (sealed, core/run_seal.h), export rewrites it, and deploy, eval and export
// read it through read_run_manifest, which refuses an unsealed or changed run.json, weights that
// do not match, unknown fields and values of the wrong type or out of the vocabulary, in one
// line naming the file.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data_formats/episode.h"
#include "perception/cache.h"
#include "policy/codec.h"

namespace dq::policy {

struct RunManifest {
  std::string schema = "dq.policy_run";
  HandScheme hand = HandScheme::kCode;
  Normalization normalization;
  perception::CloudConfig cloud;
  std::vector<episode::CameraInfo> cameras;  // the training data's (those of its first trained episode)
  int horizon = 0;
  ActionTarget action_source = ActionTarget::kCommand;  // runs without it: the commands
  std::string quant;                        // the quantizer folder dq train was given (absolute; "" for raw/separate)
  std::optional<std::string> quant_copy;    // the run's own copy of its re-index, relative to the run folder
  std::string quant_reindex_sha256;         // the quantizer's reindex.json it was trained with
  std::string task;
  std::string weights = "policy.safetensors";     // relative to the run folder
  std::optional<std::string> weights_dtype;       // "F16" | "F32" (written by dq export)
  DeploySettings deploy;
  std::optional<std::string> weights_sha256;      // absent only before the first weights exist
  std::optional<std::string> run_sha256;          // the seal (core/run_seal.h)
};
template <class F>
void fields(RunManifest& m, F&& f) {
  f("schema", m.schema);
  f("hand", m.hand);
  f("normalization", m.normalization);
  f("cloud", m.cloud);
  f("cameras", m.cameras);
  f("horizon", m.horizon);
  f("action_source", m.action_source);
  f("quant", m.quant);
  f("quant_copy", m.quant_copy);
  f("quant_reindex_sha256", m.quant_reindex_sha256);
  f("task", m.task);
  f("weights", m.weights);
  f("weights_dtype", m.weights_dtype);
  f("deploy", m.deploy);
  f("weights_sha256", m.weights_sha256);
  f("run_sha256", m.run_sha256);
}

// run.json's JSON (every field; the optional ones only when set).
nlohmann::json to_json(const RunManifest& m);
// From run.json's JSON; throws dq::Error(where, ...) for an unknown field, a wrong type, an
// unknown scheme or action target, a schema other than dq.policy_run.
RunManifest run_manifest_from_json(const nlohmann::json& j, const std::string& where);
// RUN/run.json, sealed and with its weights' hash checked (core/run_seal.h: read_sealed_run).
RunManifest read_run_manifest(const std::string& run_dir);
// Writes m to dir/run.json sealed with the weights' hash (m.weights_sha256 must be set).
void write_run_manifest(const std::string& dir, RunManifest m);

}  // namespace dq::policy
