// data_formats: checking and repairing episodes (`dq data validate`, `dq data recover`).
//
// validate() reads an episode without changing it and lists every problem with its file and
// byte offset, classed as recoverable (recover() can make the episode valid, losing at most
// the frames it names) or fatal (meta.json unreadable, a newer schema, ...).
// recover() never deletes bytes: torn record tails, temp files and orphan images are moved
// under recovered/<time>/, bad frames are listed in recovery.json and skipped by readers,
// and an episode whose writer died gets annotations.json with outcome "unknown".
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace dq::episode {

enum class Severity { kRecoverable, kFatal };

struct Problem {
  std::string where;  // "<file>" or "<file>:<byte offset>"
  std::string what;
  Severity severity;
};

struct ValidationReport {
  std::filesystem::path dir;
  std::vector<Problem> problems;
  int64_t records = 0;    // complete records in lowdim.bin
  int64_t frames_ok = 0;  // frames a reader will return (after known exclusions)
  bool fatal() const;
  bool clean() const { return problems.empty(); }
};

// Exit codes of `dq data validate`.
inline constexpr int kValidateClean = 0;
inline constexpr int kValidateRecoverable = 3;
inline constexpr int kValidateFatal = 4;

struct ValidateOptions {
  bool decode_images = false;  // fully decode every PNG (slow), not just check its header
};

ValidationReport validate(const std::filesystem::path& episode_dir, const ValidateOptions& opt = {});

struct RecoveryReport {
  int64_t frames_kept = 0;
  int64_t frames_lost = 0;            // distinct frames lost by this recovery
  std::vector<int64_t> lost_seqs;
  std::vector<std::string> actions;   // what was done, one line each
  std::filesystem::path moved_to;     // recovered/<time>/ if anything was moved
};

// Makes a recoverable episode valid. Throws dq::Error if the episode has fatal problems.
// A clean episode is left untouched (frames_lost = 0, no actions).
RecoveryReport recover(const std::filesystem::path& episode_dir);

}  // namespace dq::episode

namespace dq::episode {
// The episode directories named by `path`: the episode itself if it holds meta.json (or
// looks like one: lowdim.bin, cameras/), else every such subdirectory of a dataset, sorted.
// Throws dq::Error if the path does not exist or holds no episodes.
std::vector<std::filesystem::path> find_episode_dirs(const std::filesystem::path& path);
}  // namespace dq::episode
