// dq/core: provenance. Every stage that writes an output folder records in it the exact
// command line, the dq version and build, the time, and the hashes of its inputs, in
// <out>/provenance.json, so any result can be traced and rerun.
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace dq {

// The process's command line, set once by the CLI (argv as given).
void set_command_line(const std::vector<std::string>& argv);
const std::vector<std::string>& command_line();
// The command line as one shell-quoted string that can be pasted back into a shell.
std::string command_line_string();

struct InputRecord {
  std::string role;     // "dataset", "quantizer", "checkpoint", ...
  std::string path;     // as given
  std::string sha256;   // content hash (for a dataset: its fingerprint, see data_formats)
  nlohmann::json extra = nlohmann::json::object();
};

// A provenance object: command, argv, cwd, dq version, git commit, build facts, UTC time,
// hostname, and the inputs.
nlohmann::json make_provenance(const std::vector<InputRecord>& inputs,
                               const nlohmann::json& extra = nlohmann::json::object());

// Writes make_provenance(...) to <out_dir>/provenance.json atomically.
void write_provenance(const std::string& out_dir, const std::vector<InputRecord>& inputs,
                      const nlohmann::json& extra = nlohmann::json::object());

// "2026-12-12T05:34:16Z"
std::string utc_now_iso8601();

}  // namespace dq
