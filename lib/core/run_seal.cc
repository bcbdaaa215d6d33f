#include "core/run_seal.h"

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"

namespace dq {

namespace stdfs = std::filesystem;
using nlohmann::json;

std::string run_seal(const json& run, const std::string& where) {
  json content = run;
  if (content.is_object()) content.erase("run_sha256");
  try {
    return sha256_hex("dq.run_seal v1\n" + content.dump());
  } catch (const json::exception& e) {
    throw Error(where, std::string("cannot be sealed: ") + e.what());
  }
}

void seal_run(json* run, const std::string& where) {
  if (!run->is_object() || !run->contains("weights_sha256") || !(*run)["weights_sha256"].is_string() ||
      (*run)["weights_sha256"].get<std::string>().empty())
    throw Error(where, "cannot be sealed without the weights' SHA-256 (weights_sha256)");
  (*run)["run_sha256"] = run_seal(*run, where);
}

bool run_seal_ok(const json& run) {
  if (!run.is_object() || !run.contains("run_sha256") || !run["run_sha256"].is_string()) return false;
  try {
    return run["run_sha256"].get<std::string>() == run_seal(run);
  } catch (const Error&) {
    return false;
  }
}

json read_sealed_run(const stdfs::path& run_dir) {
  const stdfs::path rj = run_dir / "run.json";
  if (!stdfs::exists(rj)) throw Error(rj.string(), "not a dq train run (no run.json)");
  json run;
  try {
    run = json::parse(fs::read_file(rj));
  } catch (const json::exception&) {
    throw Error(rj.string(), "invalid JSON");
  }
  if (!run.is_object()) throw Error(rj.string(), "not a JSON object");
  const std::string dir = run_dir.string();
  std::string want, name;
  try {
    want = run.value("weights_sha256", "");
    name = run.value("weights", "policy.safetensors");
  } catch (const json::exception& e) {
    throw Error(rj.string(), e.what());
  }
  const stdfs::path weights = run_dir / name;
  if (!stdfs::exists(weights)) throw Error(weights.string(), "policy weights missing");
  if (!run.contains("run_sha256"))
    throw Error(rj.string(), fmt::format("not sealed (no run_sha256: a run from before dq sealed its runs, or one "
                                         "written by hand); if its content is what was trained, seal it: dq seal {}",
                                         dir));
  if (!run_seal_ok(run))
    throw Error(rj.string(), fmt::format("changed since it was sealed (run_sha256 does not match its content: the "
                                         "normalisation, cloud, cameras or deploy limits may not be what was trained); "
                                         "restore it, or if the change is deliberate re-seal it: dq seal --reseal {}",
                                         dir));
  if (want.empty())
    throw Error(rj.string(), fmt::format("no weights_sha256 (the weights are not covered by the seal); seal it: dq seal "
                                         "--reseal {}",
                                         dir));
  if (sha256_file(weights.string()) != want)
    throw Error(weights.string(), "policy weights do not match the SHA-256 in run.json (damaged or replaced file)");
  return run;
}

SealRecord seal_run_folder(const stdfs::path& dir, bool reseal) {
  SealRecord rec;
  const stdfs::path rj = dir / "run.json";
  rec.run_json = rj.string();
  if (!stdfs::exists(rj)) throw Error(rj.string(), "not a dq train run or checkpoint (no run.json)");
  const std::string text = fs::read_file(rj);
  rec.old_sha256 = sha256_hex(text);
  json run;
  try {
    run = json::parse(text);
  } catch (const json::exception&) {
    throw Error(rj.string(), "invalid JSON");
  }
  if (!run.is_object()) throw Error(rj.string(), "not a JSON object");
  std::string name, recorded;
  try {
    name = run.value("weights", "policy.safetensors");
    recorded = run.value("weights_sha256", "");
  } catch (const json::exception& e) {
    throw Error(rj.string(), e.what());
  }
  const stdfs::path weights = dir / name;
  rec.weights = weights.string();
  if (!stdfs::exists(weights)) throw Error(weights.string(), "policy weights missing: nothing to seal");
  rec.weights_sha256 = sha256_file(weights.string());
  if (!recorded.empty() && recorded != rec.weights_sha256)
    throw Error(weights.string(), "does not match the weights_sha256 in run.json (damaged or replaced): not sealed; "
                                  "restore the weights the run was trained with");
  if (run.contains("run_sha256")) {
    if (run_seal_ok(run)) {
      rec.run_sha256 = run["run_sha256"].get<std::string>();
      return rec;
    }
    if (!reseal)
      throw Error(rj.string(), "changed since it was sealed (run_sha256 does not match its content); check what "
                               "changed and, if it is deliberate, seal it again with --reseal");
  }
  run["weights_sha256"] = rec.weights_sha256;
  seal_run(&run, rj.string());
  rec.run_sha256 = run["run_sha256"].get<std::string>();
  fs::atomic_write(rj, run.dump(2) + "\n");
  rec.sealed = true;
  return rec;
}

}  // namespace dq
