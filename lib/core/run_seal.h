// dq/core: run.json's seal. A run folder's run.json is what deploy and eval read besides the
// weights — the scheme, the normalisation, the cloud crop, the cameras, the deploy limits — so a
// changed run.json changes what reaches the arm as surely as changed weights. dq train (and dq
// export, dq seal) therefore write, next to `weights_sha256` (the weights file's SHA-256),
// `run_sha256`: the SHA-256 of "dq.run_seal v1\n" followed by run.json's canonical form without
// `run_sha256` itself (nlohmann::json's compact dump: keys sorted, no spaces, numbers in their
// shortest round-trip form). It covers `weights_sha256`, hence the weights too. Deploy and eval
// read a run only through read_sealed_run(), which refuses a run whose seal or weights hash is
// missing or wrong, in one line naming the file and what to do.
//
// The seal is an integrity check (an edited, truncated or swapped run.json, a replaced weights
// file), not a signature: anyone who can write the folder can also run `dq seal`.
#pragma once
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

namespace dq {

// The seal of `run` (its "run_sha256" field, if any, left out). Throws dq::Error(where) if the
// JSON cannot be dumped (invalid UTF-8 in a string).
std::string run_seal(const nlohmann::json& run, const std::string& where = "run.json");

// Sets run["run_sha256"]; run must hold a non-empty "weights_sha256" (dq::Error(where) otherwise).
void seal_run(nlohmann::json* run, const std::string& where = "run.json");

// Whether run["run_sha256"] is present and matches its content.
bool run_seal_ok(const nlohmann::json& run);

// Reads <run_dir>/run.json and checks, in this order: it exists and is JSON; it carries a
// run_sha256 and that matches its content; it carries weights_sha256 and the weights file it names
// (run["weights"], default policy.safetensors) exists and has that SHA-256. Returns the JSON;
// throws dq::Error naming run.json (or the weights) otherwise, with the fix (dq seal) in the line.
nlohmann::json read_sealed_run(const std::filesystem::path& run_dir);

// What seal_run_folder() did to one folder's run.json.
struct SealRecord {
  std::string run_json, weights;        // paths
  std::string old_sha256, weights_sha256, run_sha256;  // run.json's file before; the hashes written
  bool sealed = false;                  // false: it was sealed and intact already, left as it was
};
// dq seal's work on one run or checkpoint folder: writes weights_sha256 (the weights' SHA-256)
// and run_sha256 into dir/run.json. Refuses (dq::Error) weights that differ from a recorded
// weights_sha256 (sealing would bless replaced weights) and a run.json whose seal is broken
// unless `reseal`; an intact seal is left as it is.
SealRecord seal_run_folder(const std::filesystem::path& dir, bool reseal);

}  // namespace dq
