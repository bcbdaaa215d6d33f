#include "deploy/protocol.h"

#include <cmath>
#include <set>

#include <fmt/format.h>

#include "core/config.h"
#include "core/config_table.h"
#include "core/error.h"
#include "core/fs.h"
#include "deploy/control_loop.h"
#include "deploy/ensemble.h"

namespace dq::deploy {

namespace stdfs = std::filesystem;
using nlohmann::json;


Protocol parse_protocol(const std::string& text, const std::string& where) {
  const json root = config::parse_yaml(text, where);
  if (!root.is_object()) throw Error(where, "protocol must be a YAML mapping");
  Protocol p;
  config_table::from_json(root, p, where);
  if (p.task.empty()) throw Error(where, "missing 'task'");
  if (p.trials < 1) throw Error(where, "'trials' must be >= 1");
  if (p.max_steps < 1) throw Error(where, "'max_steps' must be >= 1");
  if (!p.seeds.empty() && p.seed_start) throw Error(where, "give either 'seeds' or 'seed_start', not both");
  if (root.contains("seeds")) {
    if (static_cast<int>(p.seeds.size()) != p.trials)
      throw Error(where, fmt::format("{} seeds for {} trials", p.seeds.size(), p.trials));
    if (std::set<uint64_t>(p.seeds.begin(), p.seeds.end()).size() != p.seeds.size())
      throw Error(where, "seeds repeat: each trial needs its own placement");
  } else {
    const uint64_t s0 = p.seed_start.value_or(1000);
    for (int i = 0; i < p.trials; ++i) p.seeds.push_back(s0 + static_cast<uint64_t>(i));
  }
  if (p.phases.empty()) throw Error(where, "'phases' must list the phases scored");
  if (p.policies.empty()) throw Error(where, "'policies' must list at least one {name, ckpt}");
  std::set<std::string> names;
  for (const auto& e : p.policies) {
    if (e.name.empty() || e.ckpt.empty()) throw Error(where, "each policy needs 'name' and 'ckpt'");
    if (e.name.find('/') != std::string::npos) throw Error(where, "invalid policy name '" + e.name + "'");
    if (!names.insert(e.name).second) throw Error(where, "policy name '" + e.name + "' repeats");
    try {
      if (e.inference) parse_inference_mode(*e.inference);
      if (e.ensemble) parse_ensemble_mode(*e.ensemble);
    } catch (const UsageError& u) {
      throw Error(where, fmt::format("policy '{}': {}", e.name, u.what()));
    }
    if (e.inference_steps && *e.inference_steps < 0)
      throw Error(where, "policy '" + e.name + "': inference_steps must be a whole number >= 0 (0: the trained value)");
    if (e.replan_every && *e.replan_every < 1)
      throw Error(where, "policy '" + e.name + "': replan_every must be >= 1");
  }
  return p;
}

Protocol load_protocol(const std::string& path) { return parse_protocol(fs::read_file(path), path); }

stdfs::path trial_path(const stdfs::path& out, const std::string& policy, int trial) {
  return out / "trials" / policy / fmt::format("trial_{:03d}.json", trial);
}

void write_trial(const stdfs::path& out, const TrialResult& r) {
  json ph = json::array();
  for (const auto& [name, ok] : r.phases) ph.push_back({{"phase", name}, {"success", ok}});
  json j = {{"policy", r.policy}, {"trial", r.trial}, {"seed", r.seed}, {"phases", ph}, {"steps", r.steps}, {"extra", r.extra}};
  stdfs::path p = trial_path(out, r.policy, r.trial);
  fs::make_dirs(p.parent_path());
  fs::atomic_write(p, j.dump(2) + "\n");
}

std::vector<TrialResult> read_trials(const stdfs::path& out, const Protocol& p) {
  std::vector<TrialResult> rs;
  for (const auto& pol : p.policies)
    for (int t = 0; t < p.trials; ++t) {
      stdfs::path f = trial_path(out, pol.name, t);
      if (!stdfs::exists(f)) continue;
      json j;
      try {
        j = json::parse(fs::read_file(f));
      } catch (const json::exception&) {
        throw Error(f.string(), "invalid trial JSON (delete it to rerun the trial)");
      }
      TrialResult r;
      r.policy = j.value("policy", "");
      r.trial = j.value("trial", -1);
      r.seed = j.value("seed", uint64_t{0});
      r.steps = j.value("steps", 0);
      r.extra = j.value("extra", json::object());
      if (r.policy != pol.name || r.trial != t || r.seed != p.seeds[t])
        throw Error(f.string(), "trial file does not match the protocol (policy, trial or seed differ)");
      for (const auto& ph : j["phases"]) r.phases.push_back({ph["phase"], ph["success"]});
      rs.push_back(std::move(r));
    }
  return rs;
}

Interval wilson_interval(int k, int n, double z) {
  if (n <= 0) return {0.0, 1.0};
  double p = static_cast<double>(k) / n, z2 = z * z;
  double d = 1 + z2 / n, c = (p + z2 / (2.0 * n)) / d;
  double h = z * std::sqrt(p * (1 - p) / n + z2 / (4.0 * n * n)) / d;
  return {std::max(0.0, c - h), std::min(1.0, c + h)};
}

Summary summarize(const Protocol& p, const std::vector<TrialResult>& results) {
  Summary s;
  s.phases = p.phases;
  for (const auto& pol : p.policies) s.policies.push_back(pol.name);
  s.cells.assign(s.policies.size(), std::vector<SummaryCell>(s.phases.size()));
  for (const auto& r : results) {
    auto pi = std::find(s.policies.begin(), s.policies.end(), r.policy) - s.policies.begin();
    if (pi == static_cast<long>(s.policies.size())) continue;
    for (size_t k = 0; k < s.phases.size(); ++k) {
      bool ok = false;
      for (const auto& [name, success] : r.phases)
        if (name == s.phases[k]) ok = success;
      s.cells[pi][k].trials++;
      s.cells[pi][k].successes += ok;
    }
  }
  for (const auto& row : s.cells) {
    double sum = 0;
    for (const auto& c : row) sum += c.rate();
    s.average.push_back(row.empty() ? 0.0 : sum / row.size());
  }
  return s;
}

std::string summary_markdown(const Summary& s, const std::string& task) {
  std::string out = "| Policy |";
  for (const auto& ph : s.phases) out += " " + task + ": " + ph + " |";
  out += " Avg. |\n|---|";
  for (size_t i = 0; i < s.phases.size(); ++i) out += "---|";
  out += "---|\n";
  for (size_t p = 0; p < s.policies.size(); ++p) {
    out += "| " + s.policies[p] + " |";
    for (const auto& c : s.cells[p]) {
      auto ci = c.ci();
      out += fmt::format(" {:.0f}% ({}/{}, CI {:.0f}–{:.0f}%) |", 100 * c.rate(), c.successes, c.trials, 100 * ci.low,
                         100 * ci.high);
    }
    out += fmt::format(" {:.2f}% |\n", 100 * s.average[p]);
  }
  out += "\nCI: 95% Wilson score interval. Avg.: mean of the phase success rates.\n";
  return out;
}

std::string summary_csv(const Summary& s) {
  std::string out = "policy,phase,successes,trials,rate,ci_low,ci_high\n";
  for (size_t p = 0; p < s.policies.size(); ++p) {
    for (size_t k = 0; k < s.phases.size(); ++k) {
      const auto& c = s.cells[p][k];
      auto ci = c.ci();
      out += fmt::format("{},{},{},{},{:.6f},{:.6f},{:.6f}\n", s.policies[p], s.phases[k], c.successes, c.trials, c.rate(),
                         ci.low, ci.high);
    }
    out += fmt::format("{},average,,,{:.6f},,\n", s.policies[p], s.average[p]);
  }
  return out;
}

}  // namespace dq::deploy
