// dq view: an evaluation folder (dq eval --out) and a run folder (dq train --out).
#include <algorithm>
#include <fstream>
#include <map>
#include <sstream>
#include <system_error>

#include "core/error.h"
#include "core/fs.h"
#include "view/internal/content.h"

namespace dq::view::internal {

using nlohmann::json;

namespace {

// One CSV line's fields ("..." quoting with "" inside, as dq's writers and spreadsheets do).
std::vector<std::string> csv_fields(const std::string& line) {
  std::vector<std::string> out(1);
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') out.back() += '"', ++i;
      else if (c == '"') quoted = false;
      else out.back() += c;
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.emplace_back();
    } else if (c != '\r') {
      out.back() += c;
    }
  }
  return out;
}

std::vector<std::vector<std::string>> read_csv(const stdfs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(fs::read_file(p));
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) rows.push_back(csv_fields(line));
  return rows;
}

json number_or_null(const std::string& s) {
  if (s.empty()) return nullptr;
  try {
    size_t used = 0;
    const double v = std::stod(s, &used);
    if (used == s.size()) return v;
  } catch (const std::exception&) {
  }
  return s;
}

json read_json_file(const stdfs::path& p) {
  try {
    return json::parse(fs::read_file(p));
  } catch (const json::exception& e) {
    throw Error(p.string(), std::string("not JSON: ") + e.what());
  }
}

// A file inside `dir` named by the trial (a path relative to the folder), as a /file/ link;
// null when it is not there.
json file_link(const stdfs::path& dir, const json& rel) {
  if (!rel.is_string()) return nullptr;
  const std::string r = rel.get<std::string>();
  std::error_code ec;
  if (r.empty() || r.find("..") != std::string::npos || !stdfs::is_regular_file(dir / r, ec)) return nullptr;
  return "/file/" + r;
}

}  // namespace

bool is_eval_dir(const stdfs::path& dir) {
  std::error_code ec;
  return stdfs::is_regular_file(dir / "results.csv", ec) || stdfs::is_directory(dir / "trials", ec);
}

bool is_run_dir(const stdfs::path& dir) {
  std::error_code ec;
  return stdfs::is_regular_file(dir / "run.json", ec) || stdfs::is_regular_file(dir / "loss.csv", ec);
}

json results_table(const stdfs::path& csv) {
  json t = {{"phases", json::array()}, {"rows", json::array()}};
  const auto rows = read_csv(csv);
  if (rows.empty() || rows[0].size() < 7 || rows[0][0] != "policy")
    throw Error(csv.string(), "not a dq eval results table (policy,phase,successes,trials,rate,ci_low,ci_high)");
  std::map<std::string, size_t> at;  // policy -> row
  for (size_t i = 1; i < rows.size(); ++i) {
    const auto& r = rows[i];
    if (r.size() < 7) continue;
    if (!at.count(r[0])) {
      at[r[0]] = t["rows"].size();
      t["rows"].push_back({{"policy", r[0]}, {"cells", json::object()}, {"average", nullptr}});
    }
    json& row = t["rows"][at[r[0]]];
    if (r[1] == "average") {
      row["average"] = number_or_null(r[4]);
      continue;
    }
    if (std::find(t["phases"].begin(), t["phases"].end(), r[1]) == t["phases"].end()) t["phases"].push_back(r[1]);
    row["cells"][r[1]] = {{"successes", number_or_null(r[2])}, {"trials", number_or_null(r[3])},
                          {"rate", number_or_null(r[4])}, {"ci_low", number_or_null(r[5])},
                          {"ci_high", number_or_null(r[6])}};
  }
  return t;
}

json eval_json(const stdfs::path& dir) {
  json j;
  j["table"] = stdfs::exists(dir / "results.csv") ? results_table(dir / "results.csv") : json(nullptr);
  j["title"] = "";
  if (stdfs::exists(dir / "results.md")) {
    std::istringstream md(fs::read_file(dir / "results.md"));
    std::string first;
    std::getline(md, first);
    if (first.rfind("# ", 0) == 0) j["title"] = first.substr(2);
  }
  json trials = json::array();
  std::vector<stdfs::path> files;
  std::error_code ec;
  if (stdfs::is_directory(dir / "trials", ec))
    for (const auto& pol : stdfs::directory_iterator(dir / "trials"))
      if (pol.is_directory())
        for (const auto& f : stdfs::directory_iterator(pol.path()))
          if (f.path().extension() == ".json" && f.path().filename().string().rfind("trial_", 0) == 0)
            files.push_back(f.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    const json t = read_json_file(f);
    const json extra = t.value("extra", json::object());
    bool ok = true;
    json phases = json::array();
    for (const auto& p : t.value("phases", json::array())) {
      const bool s = p.value("success", false);
      ok = ok && s;
      phases.push_back({{"phase", p.value("phase", "")}, {"success", s}});
    }
    trials.push_back({{"policy", t.value("policy", f.parent_path().filename().string())},
                      {"trial", t.value("trial", -1)}, {"seed", t.value("seed", 0)}, {"steps", t.value("steps", 0)},
                      {"success", ok}, {"phases", phases}, {"stop_reason", extra.value("stop_reason", "")},
                      {"video", file_link(dir, extra.value("video", json()))},
                      {"plot", file_link(dir, extra.value("plot", json()))},
                      {"file", "/file/" + stdfs::relative(f, dir).generic_string()}});
  }
  // Failures first, then as recorded (policy, trial).
  std::stable_sort(trials.begin(), trials.end(),
                   [](const json& a, const json& b) { return !a["success"].get<bool>() && b["success"].get<bool>(); });
  j["trials"] = trials;
  return j;
}

namespace {

// Evaluation folders within two levels below the run's parent (and inside the run) whose
// provenance.json names the run, or one of its checkpoints, as a "checkpoint" input.
json find_evaluations(const stdfs::path& run) {
  json found = json::array();
  std::error_code ec;
  const stdfs::path self = stdfs::weakly_canonical(run, ec);
  const stdfs::path root = self.parent_path();
  std::vector<stdfs::path> candidates;
  int budget = 5000;  // directory entries looked at
  std::vector<std::pair<stdfs::path, int>> stack = {{root, 0}};
  while (!stack.empty() && budget > 0) {
    auto [d, depth] = stack.back();
    stack.pop_back();
    if (stdfs::is_regular_file(d / "results.csv", ec) && stdfs::is_regular_file(d / "provenance.json", ec))
      candidates.push_back(d);
    if (depth >= 3) continue;
    for (auto it = stdfs::directory_iterator(d, ec); !ec && it != stdfs::directory_iterator() && budget > 0;
         it.increment(ec), --budget) {
      const std::string name = it->path().filename().string();
      if (it->is_directory(ec) && !it->is_symlink(ec) && name != "checkpoints" && name != "trials" &&
          name != "videos" && name[0] != '.')
        stack.push_back({it->path(), depth + 1});
    }
  }
  std::sort(candidates.begin(), candidates.end());
  for (const auto& d : candidates) {
    json prov;
    try {
      prov = read_json_file(d / "provenance.json");
    } catch (const Error&) {
      continue;
    }
    const stdfs::path cwd = prov.value("cwd", std::string());
    for (const auto& in : prov.value("inputs", json::array())) {
      if (in.value("role", "") != "checkpoint") continue;
      stdfs::path p = in.value("path", std::string());
      if (p.is_relative()) p = cwd / p;
      const stdfs::path c = stdfs::weakly_canonical(p, ec);
      std::string which;
      if (c == self) which = "run";
      else if (c.parent_path() == self / "checkpoints") which = c.filename().string();
      if (which.empty()) continue;
      json e = {{"path", stdfs::relative(d, root, ec).generic_string()}, {"checkpoint", which},
                {"policy", in.value("name", "")}, {"table", nullptr}};
      try {
        e["table"] = results_table(d / "results.csv");
      } catch (const Error&) {
      }
      found.push_back(e);
    }
  }
  return found;
}

}  // namespace

json run_json(const stdfs::path& dir) {
  json j;
  j["name"] = dir.filename().string();
  json loss = {{"columns", json::array()}, {"rows", json::array()}};
  if (stdfs::exists(dir / "loss.csv")) {
    const auto rows = read_csv(dir / "loss.csv");
    if (!rows.empty()) {
      loss["columns"] = rows[0];
      for (size_t i = 1; i < rows.size(); ++i) {
        json r = json::array();
        for (const auto& v : rows[i]) r.push_back(number_or_null(v));
        loss["rows"].push_back(r);
      }
    }
  }
  j["loss"] = loss;
  j["loss_png"] = stdfs::exists(dir / "loss.png") ? json("/file/loss.png") : json(nullptr);
  j["config"] = stdfs::exists(dir / "train_config.json") ? read_json_file(dir / "train_config.json") : json(nullptr);
  // run.json's scalars (scheme, action layout, defaults; not the camera and normalisation arrays).
  json facts = json::object();
  if (stdfs::exists(dir / "run.json")) {
    const json run = read_json_file(dir / "run.json");  // kept: items() refers to it
    for (const auto& [k, v] : run.items())
      if (v.is_primitive()) facts[k] = v;
  }
  j["run"] = facts;
  json cks = json::array();
  std::error_code ec;
  std::vector<stdfs::path> dirs;
  if (stdfs::is_directory(dir / "checkpoints", ec))
    for (const auto& e : stdfs::directory_iterator(dir / "checkpoints"))
      if (e.is_directory() && e.path().filename().string().rfind("epoch_", 0) == 0) dirs.push_back(e.path());
  std::sort(dirs.begin(), dirs.end());
  for (const auto& d : dirs) {
    uintmax_t bytes = 0;
    for (const auto& f : stdfs::directory_iterator(d))
      if (f.is_regular_file()) bytes += f.file_size();
    int epoch = -1;
    try {
      epoch = std::stoi(d.filename().string().substr(6));
    } catch (const std::exception&) {
    }
    cks.push_back({{"name", d.filename().string()}, {"epoch", epoch}, {"bytes", bytes},
                   {"deployable", stdfs::exists(d / "deploy.safetensors") && stdfs::exists(d / "run.json")}});
  }
  j["checkpoints"] = cks;
  j["evaluations"] = find_evaluations(dir);
  return j;
}

}  // namespace dq::view::internal
