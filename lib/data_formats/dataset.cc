// Datasets: a directory of episodes plus index.json (EPISODE.md §Datasets).
#include <algorithm>
#include <set>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/provenance.h"
#include "data_formats/episode.h"

namespace dq::episode {

using nlohmann::json;

namespace {

std::vector<std::string> episode_dirs(const stdfs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : stdfs::directory_iterator(dir, ec)) {
    if (e.is_directory() && stdfs::exists(e.path() / "meta.json")) names.push_back(e.path().filename().string());
  }
  if (ec) throw Error(dir.string(), "cannot list directory: " + ec.message());
  std::sort(names.begin(), names.end());
  return names;
}

// Cheap change detector for one episode: sizes of the files that can change.
std::string stamp(const stdfs::path& ep) {
  std::string s;
  for (const char* f : {"meta.json", "lowdim.bin", "annotations.json", "recovery.json"}) {
    std::error_code ec;
    auto sz = stdfs::file_size(ep / f, ec);
    s += ec ? "-" : std::to_string(sz);
    s += ",";
  }
  return s;
}

EpisodeSummary summarize(const Episode& ep) {
  EpisodeSummary s;
  s.name = ep.name();
  s.task = ep.meta().task;
  s.outcome = ep.closed() ? ep.annotations().outcome : "open";
  s.source = ep.meta().source;
  s.frames = ep.num_frames();
  s.duration = ep.duration();
  s.cameras = static_cast<int>(ep.meta().cameras.size());
  return s;
}

}  // namespace

Dataset Dataset::open(const stdfs::path& dir) {
  if (!stdfs::is_directory(dir)) throw Error(dir.string(), stdfs::exists(dir) ? "not a directory" : "dataset not found");
  Dataset ds;
  ds.dir_ = dir;
  auto names = episode_dirs(dir);
  if (names.empty() && stdfs::exists(dir / "meta.json"))
    throw Error(dir.string(), "this is an episode, not a dataset (give its parent directory)");
  if (names.empty() && !stdfs::exists(dir / "index.json"))
    throw Error(dir.string(), "not a dq dataset (no episode folders, no index.json)");
  // Try the index first.
  stdfs::path ip = dir / "index.json";
  if (stdfs::exists(ip)) {
    try {
      json j = json::parse(fs::read_file(ip));
      std::vector<EpisodeSummary> eps;
      bool current = j.value("schema", "") == "dq.dataset" && j["episodes"].size() == names.size();
      for (size_t i = 0; current && i < names.size(); ++i) {
        const json& e = j["episodes"][i];
        if (e.value("name", "") != names[i] || e.value("stamp", "") != stamp(dir / names[i])) {
          current = false;
          break;
        }
        eps.push_back({e["name"], e.value("task", ""), e.value("outcome", ""), e.value("source", ""),
                       e.value("frames", int64_t{0}), e.value("duration", 0.0), e.value("cameras", 0)});
      }
      if (current) {
        ds.episodes_ = std::move(eps);
        return ds;
      }
    } catch (const json::exception&) {
      // A damaged index is only a cache: fall through to a scan.
    }
  }
  for (const auto& n : names) ds.episodes_.push_back(summarize(Episode::open(dir / n)));
  return ds;
}

void Dataset::write_index(const stdfs::path& dir) {
  json eps = json::array();
  for (const auto& n : episode_dirs(dir)) {
    Episode ep = Episode::open(dir / n);
    EpisodeSummary s = summarize(ep);
    eps.push_back({{"name", s.name}, {"task", s.task}, {"outcome", s.outcome}, {"source", s.source},
                   {"frames", s.frames}, {"duration", s.duration}, {"cameras", s.cameras},
                   {"stamp", stamp(dir / n)}});
  }
  json j = {{"schema", "dq.dataset"}, {"version", 1}, {"updated_utc", utc_now_iso8601()}, {"episodes", eps}};
  fs::atomic_write(dir / "index.json", j.dump(2) + "\n", false);
}

std::string Dataset::next_episode_name(const stdfs::path& dir) {
  int64_t next = 0;
  std::error_code ec;
  for (const auto& e : stdfs::directory_iterator(dir, ec)) {
    std::string n = e.path().filename().string();
    if (n.rfind("ep_", 0) == 0) {
      try {
        next = std::max<int64_t>(next, std::stoll(n.substr(3)) + 1);
      } catch (...) {
      }
    }
  }
  return fmt::format("ep_{:06d}", next);
}

std::string Dataset::fingerprint() const {
  Sha256 h;
  for (size_t i = 0; i < episodes_.size(); ++i) {
    h.update(episodes_[i].name + "=" + episode(i).content_hash() + "\n");
  }
  return h.hex();
}

std::vector<std::string> Dataset::split(const std::string& split_name, const std::string& part) const {
  stdfs::path p = dir_ / "splits" / (split_name + ".json");
  if (!stdfs::exists(p)) throw Error(p.string(), "split not found (make it with: dq data split " + dir_.string() + ")");
  json j;
  try {
    j = json::parse(fs::read_file(p));
  } catch (const json::exception&) {
    throw Error(p.string(), "invalid JSON");
  }
  if (!j.contains(part)) throw Error(p.string(), "split has no part '" + part + "' (train|val)");
  auto names = j[part].get<std::vector<std::string>>();
  std::set<std::string> have;
  for (const auto& e : episodes_) have.insert(e.name);
  for (const auto& n : names)
    if (!have.count(n)) throw Error(p.string(), "split names episode '" + n + "' which is not in the dataset");
  return names;
}

}  // namespace dq::episode
