// dq eval: scripted multi-trial evaluation protocols, with a Table-I style summary.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <memory>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "deploy/control_loop.h"
#include "deploy/protocol.h"

namespace dq::cli {
namespace {

namespace stdfs = std::filesystem;

struct Opts {
  std::string protocol, out;
  int jobs = 1, width = 320, height = 240;
  bool no_egl = false;
};

deploy::TrialResult run_trial(const deploy::Protocol& p, const deploy::PolicyEntry& pol, int trial, const Opts& o) {
  deploy::PolicyRunner runner(pol.ckpt);
  hw::SimBackendOptions so;
  so.task = p.task;
  so.seed = p.seeds[trial];
  so.width = o.width;
  so.height = o.height;
  so.allow_egl = !o.no_egl;
  // Inference: sync by default (deterministic trials; the simulated clock pauses during
  // inference); a policy entry may ask for {inference: async}, which paces the cell in real
  // time (and makes the outcome depend on the machine's speed and load, e.g. --jobs).
  deploy::LoopConfig lc;
  if (pol.options.contains("inference")) lc.inference = deploy::parse_inference_mode(pol.options["inference"].get<std::string>());
  so.realtime = lc.inference == deploy::InferenceMode::kAsync;
  if (pol.options.contains("realtime")) so.realtime = pol.options["realtime"].get<bool>();
  auto backend = hw::make_sim_backend(so);
  lc.max_steps = p.max_steps;
  lc.seed = p.seeds[trial];
  if (pol.options.contains("ensemble")) lc.ensemble = deploy::parse_ensemble_mode(pol.options["ensemble"].get<std::string>());
  if (pol.options.contains("replan_every")) lc.replan_every = pol.options["replan_every"].get<int>();
  auto rep = deploy::run_loop(*backend, runner, lc);
  deploy::TrialResult r;
  r.policy = pol.name;
  r.trial = trial;
  r.seed = p.seeds[trial];
  r.steps = rep.steps;
  for (const auto& name : p.phases) {
    bool ok = false, known = false;
    for (const auto& ph : rep.phases)
      if (ph.name == name) {
        ok = ph.success;
        known = true;
      }
    if (!known) throw Error(o.protocol, "task '" + p.task + "' has no phase '" + name + "'");
    r.phases.push_back({name, ok});
  }
  r.extra = rep.to_json();
  r.extra["realtime"] = so.realtime;
  return r;
}

int run_eval(const Opts& o) {
  auto p = deploy::load_protocol(o.protocol);
  if (p.backend != "sim")
    throw Error(o.protocol, "backend '" + p.backend + "': only the simulated backend is available in this build");
  if (o.jobs < 1) throw UsageError("--jobs must be >= 1");
  for (const auto& pol : p.policies)
    if (!stdfs::exists(stdfs::path(pol.ckpt) / "run.json")) throw Error(pol.ckpt, "policy '" + pol.name + "': not a dq train run");
  fs::make_dirs(o.out);
  std::vector<InputRecord> inputs = {{"protocol", o.protocol, sha256_file(o.protocol)}};
  for (const auto& pol : p.policies)
    inputs.push_back({"checkpoint", pol.ckpt, sha256_file((stdfs::path(pol.ckpt) / "policy.safetensors").string()), {{"name", pol.name}}});
  write_provenance(o.out, inputs);
  auto done = deploy::read_trials(o.out, p);
  std::vector<std::pair<int, int>> todo;  // (policy index, trial)
  for (size_t k = 0; k < p.policies.size(); ++k)
    for (int t = 0; t < p.trials; ++t)
      if (!stdfs::exists(deploy::trial_path(o.out, p.policies[k].name, t))) todo.push_back({static_cast<int>(k), t});
  if (!done.empty()) log::info("resuming: {} trials done, {} to run", done.size(), todo.size());
  Progress prog("eval", static_cast<int64_t>(todo.size()), "trials");
  if (o.jobs == 1 || todo.size() <= 1) {
    deploy::install_signal_handlers();
    for (auto [k, t] : todo) {
      deploy::write_trial(o.out, run_trial(p, p.policies[k], t, o));
      prog.advance();
    }
  } else {
    // Worker processes, each with its own simulator and renderer; a trial's JSON is its result.
    int jobs = std::min<int>(o.jobs, static_cast<int>(todo.size()));
    std::vector<pid_t> kids;
    for (int w = 0; w < jobs; ++w) {
      pid_t pid = ::fork();
      if (pid < 0) throw Error("fork failed");
      if (pid == 0) {
        int rc = 0;
        try {
          for (size_t i = static_cast<size_t>(w); i < todo.size(); i += static_cast<size_t>(jobs))
            deploy::write_trial(o.out, run_trial(p, p.policies[todo[i].first], todo[i].second, o));
        } catch (const Error& e) {
          std::fprintf(stderr, "dq eval: error: %s\n", e.message().c_str());
          rc = 1;
        } catch (const std::exception& e) {
          std::fprintf(stderr, "dq eval: error: %s\n", e.what());
          rc = 1;
        }
        std::fflush(nullptr);
        ::_exit(rc);
      }
      kids.push_back(pid);
    }
    int failed = 0;
    size_t finished = 0;
    while (finished < kids.size()) {
      int status = 0;
      pid_t pid = ::waitpid(-1, &status, WNOHANG);
      if (pid > 0) {
        ++finished;
        failed += !(WIFEXITED(status) && WEXITSTATUS(status) == 0);
      } else {
        ::usleep(200000);
      }
      int64_t have = 0;
      for (auto [k, t] : todo) have += stdfs::exists(deploy::trial_path(o.out, p.policies[k].name, t));
      prog.set(have);
    }
    if (failed) throw Error(o.out, fmt::format("{} worker processes failed; rerun to resume the missing trials", failed));
  }
  prog.finish();
  auto results = deploy::read_trials(o.out, p);
  auto s = deploy::summarize(p, results);
  std::string md = "# " + p.task + ": " + std::to_string(p.trials) + " trials per policy\n\n" + deploy::summary_markdown(s, p.task);
  fs::atomic_write(stdfs::path(o.out) / "results.md", md);
  fs::atomic_write(stdfs::path(o.out) / "results.csv", deploy::summary_csv(s));
  std::printf("%s", md.c_str());
  return 0;
}

CommandSpec spec() {
  return {"eval",
          "Run an evaluation protocol (YAML) and write the success table",
          "Each policy of the protocol runs every trial (one seed = one object placement) in the\n"
          "simulator, phases detected automatically. Trials are written one JSON each to\n"
          "OUT/trials/<policy>/, so an interrupted protocol resumes where it stopped. --jobs runs trials\n"
          "in parallel processes. OUT/results.md and results.csv hold success % per phase and the\n"
          "average with 95% Wilson intervals, laid out like the paper's Table I. Protocol keys: task,\n"
          "trials (20), seed_start or seeds, phases, max_steps, policies [{name, ckpt, ensemble,\n"
          "replan_every, inference (sync | async), realtime}], backend (sim). Inference is sync by default\n"
          "(deterministic trials: the simulated clock pauses while the policy runs); async runs it on its\n"
          "own thread with the cell paced in real time, so results then depend on machine speed and load.",
          {"dq eval protocols/pick_place.yaml --out out/eval --jobs 2"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("protocol", o->protocol, "Protocol YAML")->required();
            app.add_option("-o,--out", o->out, "Output folder (resumed if it holds trials)")->required();
            app.add_option("-j,--jobs", o->jobs, "Parallel trial processes")->capture_default_str();
            app.add_option("--width", o->width, "Simulated camera width")->capture_default_str();
            app.add_option("--height", o->height, "Simulated camera height")->capture_default_str();
            app.add_flag("--no-egl", o->no_egl, "Ray-cast the simulated cameras");
            return [o] { return run_eval(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
