#include "deploy/trial_split.h"

#include <charconv>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"

namespace dq::deploy {

namespace stdfs = std::filesystem;
using nlohmann::json;

Shard parse_shard(const std::string& spec) {
  const auto slash = spec.find('/');
  auto bad = [&] { return UsageError("--shard '" + spec + "': expected K/N with 0 <= K < N (K is 0-based, e.g. 0/4 .. 3/4)"); };
  if (slash == std::string::npos) throw bad();
  Shard s;
  auto num = [&](const char* b, const char* e, int& v) {
    auto [p, ec] = std::from_chars(b, e, v);
    if (ec != std::errc() || p != e || b == e) throw bad();
  };
  num(spec.data(), spec.data() + slash, s.index);
  num(spec.data() + slash + 1, spec.data() + spec.size(), s.count);
  if (s.count < 1 || s.count > 100000 || s.index < 0 || s.index >= s.count) throw bad();
  return s;
}

std::vector<std::pair<int, int>> all_trials(const Protocol& p) {
  std::vector<std::pair<int, int>> v;
  for (size_t k = 0; k < p.policies.size(); ++k)
    for (int t = 0; t < p.trials; ++t) v.push_back({static_cast<int>(k), t});
  return v;
}

std::vector<std::pair<int, int>> take_share(const std::vector<std::pair<int, int>>& list, int index, int count) {
  std::vector<std::pair<int, int>> v;
  for (size_t j = static_cast<size_t>(index); j < list.size(); j += static_cast<size_t>(count)) v.push_back(list[j]);
  return v;
}

namespace {
// The outcome of a trial file (what must agree between two copies of one trial).
json outcome(const stdfs::path& f) {
  json j;
  try {
    j = json::parse(fs::read_file(f));
  } catch (const json::exception&) {
    throw Error(f.string(), "invalid trial JSON");
  }
  return {{"policy", j.value("policy", json())}, {"trial", j.value("trial", json())}, {"seed", j.value("seed", json())},
          {"phases", j.value("phases", json())}, {"steps", j.value("steps", json())}};
}

void copy_atomically(const stdfs::path& from, const stdfs::path& to) {
  fs::make_dirs(to.parent_path());
  fs::atomic_write(to, fs::read_file(from), false);
}
}  // namespace

int merge_trials(const stdfs::path& out, const std::vector<stdfs::path>& shards, const Protocol& p) {
  int copied = 0;
  for (const auto& sh : shards) {
    if (!stdfs::is_directory(sh / "trials")) throw Error(sh.string(), "not a dq eval output folder (no trials/)");
    // read_trials checks every file against the protocol (policy, trial and seed).
    for (const TrialResult& r : read_trials(sh, p)) {
      const stdfs::path src = trial_path(sh, r.policy, r.trial), dst = trial_path(out, r.policy, r.trial);
      if (stdfs::exists(dst)) {
        if (outcome(src) != outcome(dst))
          throw Error(src.string(), fmt::format("trial {} of policy '{}' differs from {} (same seed, other outcome: were "
                                                "they run by different binaries or policies?)",
                                                r.trial, r.policy, dst.string()));
        continue;
      }
      // Media the trial links (relative to its output folder), copied before the trial file so
      // that a merge cut short leaves no trial pointing at a missing video.
      for (const char* key : {"video", "plot"})
        if (r.extra.contains(key) && r.extra[key].is_string()) {
          const stdfs::path rel = r.extra[key].get<std::string>();
          if (rel.is_absolute() || rel.lexically_normal().string().rfind("..", 0) == 0)
            throw Error(src.string(), fmt::format("{} path '{}' leaves the output folder", key, rel.string()));
          if (stdfs::exists(sh / rel)) copy_atomically(sh / rel, out / rel);
        }
      copy_atomically(src, dst);
      ++copied;
    }
  }
  return copied;
}

}  // namespace dq::deploy
