// The run manifest (run_manifest.h).
#include "policy/run_manifest.h"

#include <filesystem>

#include "core/config_table.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/run_seal.h"

namespace dq::policy {

namespace stdfs = std::filesystem;

nlohmann::json to_json(const RunManifest& m) { return config_table::to_json(m); }

RunManifest run_manifest_from_json(const nlohmann::json& j, const std::string& where) {
  RunManifest m;
  try {
    config_table::from_json(j, m, where);
  } catch (const nlohmann::json::exception& e) {
    throw Error(where, e.what());
  }
  if (m.schema != "dq.policy_run") throw Error(where, "schema '" + m.schema + "' is not dq.policy_run");
  return m;
}

RunManifest read_run_manifest(const std::string& run_dir) {
  return run_manifest_from_json(read_sealed_run(run_dir), (stdfs::path(run_dir) / "run.json").string());
}

void write_run_manifest(const std::string& dir, RunManifest m) {
  const std::string where = (stdfs::path(dir) / "run.json").string();
  if (!m.weights_sha256) throw Error(where, "a run manifest is written with its weights' hash");
  m.run_sha256.reset();
  nlohmann::json j = to_json(m);
  seal_run(&j, where);
  fs::atomic_write(where, j.dump(2) + "\n");
}

}  // namespace dq::policy
