// deploy: evaluation protocols (`dq eval`) and their result tables.
//
// A protocol (YAML) names the task, the trials (20 by default), the seeds that randomise the
// object placement, the phases scored, the step limit and the policies compared:
//
//   task: pick_place
//   trials: 20
//   seed_start: 1000          # or seeds: [1000, 1001, ...] (one per trial)
//   phases: [grasp, place]
//   max_steps: 300
//   policies:
//     - {name: DQ-RISE, ckpt: runs/code}
//     - {name: RISE, ckpt: runs/raw}
//     - {name: RISE-async, ckpt: runs/raw, inference: async}
//
// Per-policy options (unset ones take the run's deploy: settings, see PolicyRunner::
// deploy_defaults): ensemble (new|old|avg|act|hato), replan_every, inference (sync, the
// default: deterministic, the simulated clock pauses during inference | async: the policy on
// its own thread, the cell paced in real time), realtime (pacing on/off; default: on iff async),
// inference_steps (DDIM steps per prediction, 1 .. the trained timesteps; 0 or absent: the
// trained config's value; `dq eval --inference-steps` overrides it for every policy), e.g.
//     - {name: DQ-RISE-4, ckpt: runs/code, inference_steps: 4}
//
// Each trial's outcome is one JSON file, <out>/trials/<policy>/trial_<k>.json, written
// atomically when the trial ends; an interrupted protocol resumes by skipping trials whose file
// exists. The summary (Markdown and CSV) is laid out like the paper's Table I: success % per
// phase and the average, with 95% Wilson intervals.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <optional>

#include <nlohmann/json.hpp>

namespace dq::deploy {

// One policy of a protocol. The options left unset take the run's deploy: settings.
struct PolicyEntry {
  std::string name, ckpt;
  std::optional<std::string> ensemble;   // new | old | avg | act | hato
  std::optional<int> replan_every;       // 1 .. the policy's horizon
  std::optional<std::string> inference;  // sync | async
  std::optional<bool> realtime;
  std::optional<int> inference_steps;    // 0: the trained value
};
template <class F>
void fields(PolicyEntry& e, F&& f) {
  f("name", e.name);
  f("ckpt", e.ckpt);
  f("ensemble", e.ensemble);
  f("replan_every", e.replan_every);
  f("inference", e.inference);
  f("realtime", e.realtime);
  f("inference_steps", e.inference_steps);
}

struct Protocol {
  std::string task;
  int trials = 20;
  std::vector<uint64_t> seeds;          // one per trial (from seeds, or seed_start + k)
  std::optional<uint64_t> seed_start;   // as read; seeds is what the trials use
  std::vector<std::string> phases;
  int max_steps = 300;
  std::vector<PolicyEntry> policies;
  std::string backend = "sim";
};
// The protocol file's field table (core/config_table.h): one definition of its keys.
template <class F>
void fields(Protocol& p, F&& f) {
  f("task", p.task);
  f("trials", p.trials);
  f("seeds", p.seeds);
  f("seed_start", p.seed_start);
  f("phases", p.phases);
  f("max_steps", p.max_steps);
  f("policies", p.policies);
  f("backend", p.backend);
}

Protocol load_protocol(const std::string& path);  // throws dq::Error naming the file and key
Protocol parse_protocol(const std::string& yaml_text, const std::string& where);

struct TrialResult {
  std::string policy;
  int trial = 0;
  uint64_t seed = 0;
  std::vector<std::pair<std::string, bool>> phases;  // in protocol order
  int steps = 0;
  nlohmann::json extra = nlohmann::json::object();  // latency summary, episode path, notes
};

std::filesystem::path trial_path(const std::filesystem::path& out, const std::string& policy, int trial);
void write_trial(const std::filesystem::path& out, const TrialResult& r);
// Trials already recorded (for resume), in (policy, trial) order.
std::vector<TrialResult> read_trials(const std::filesystem::path& out, const Protocol& p);

struct Interval {
  double low, high;
};
// Wilson score interval for k successes in n trials (z = 1.96 for 95%).
Interval wilson_interval(int k, int n, double z = 1.959963984540054);

struct SummaryCell {
  int successes = 0, trials = 0;
  double rate() const { return trials ? static_cast<double>(successes) / trials : 0.0; }
  Interval ci() const { return wilson_interval(successes, trials); }
};
struct Summary {
  std::vector<std::string> policies, phases;
  std::vector<std::vector<SummaryCell>> cells;  // [policy][phase]
  std::vector<double> average;                  // mean of the phase rates per policy
};
Summary summarize(const Protocol& p, const std::vector<TrialResult>& results);
std::string summary_markdown(const Summary& s, const std::string& task);
std::string summary_csv(const Summary& s);

}  // namespace dq::deploy
