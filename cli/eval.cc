// dq eval: scripted multi-trial evaluation protocols, with a Table-I style summary.

#include <cctype>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <optional>

#include <fmt/format.h>

#include "calib/check.h"
#include "cli/rig_args.h"
#include "cli/command.h"
#include "exports/video.h"
#include "core/comm.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/process_pool.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "core/run_seal.h"
#include "deploy/camera_check.h"
#include "deploy/control_loop.h"
#include "deploy/protocol.h"
#include "deploy/trial_runner.h"
#include "deploy/trial_split.h"

namespace dq::cli {
namespace {

namespace stdfs = std::filesystem;
using nlohmann::json;

struct Opts {
  std::string protocol, out, record, calib, rig;
  std::string shard;                 // --shard K/N (empty: every trial)
  std::vector<std::string> merge;    // --merge SHARD_DIR...: join shards, run nothing
  std::optional<hw::Rig> real_rig;  // --rig with backend: real (trials on the rig, scored by the operator)
  std::optional<hw::SafetySpec> safety;  // the rig's (--rig)
  int jobs = 1;
  int width = 0, height = 0;  // 0: each policy's training resolution (320x240 for runs without it)
  int inference_steps = -1;   // -1: each policy's protocol option, else the trained value
  bool no_egl = false, video = false;
  std::string video_format;
  exports::VideoCodec video_codec = exports::VideoCodec::h264;  // --video-format
};


// The operator's answers on a real rig: lines from stdin (a terminal, or a pipe for scripted runs).
// Returns false at the end of the input.
bool operator_line(const std::string& prompt, std::string* line) {
  std::fprintf(stderr, "%s ", prompt.c_str());
  std::fflush(stderr);
  char buf[256];
  if (!std::fgets(buf, sizeof buf, stdin)) return false;
  *line = buf;
  while (!line->empty() && (line->back() == '\n' || line->back() == '\r' || line->back() == ' ')) line->pop_back();
  return true;
}

// Asks until the answer is y or n; throws at the end of the input (the trial is then not written,
// so a rerun asks again).
bool operator_scores(const std::string& question) {
  std::string a;
  for (;;) {
    if (!operator_line(question + " [y/n]", &a)) throw Error("dq eval", "the operator's input ended before the trial was scored");
    if (a == "y" || a == "Y" || a == "yes") return true;
    if (a == "n" || a == "N" || a == "no") return false;
  }
}

// What every trial of this run shares (deploy/trial_runner.h): the folders, the video, the rig, the
// calibration in use, the rig's safety limits, the operator's scoring.
deploy::TrialSetup trial_setup(const Opts& o) {
  deploy::TrialSetup s;
  s.protocol_path = o.protocol;
  s.out = o.out;
  s.record = o.record;
  s.video = o.video;
  s.video_codec = o.video_codec;
  s.no_egl = o.no_egl;
  s.real_rig = o.real_rig;
  const CalibrationInUse cal = calibration_in_use(o.calib);
  s.base_T_cam = cal.base_T_cam;
  s.calibration = cal.citation;
  apply_safety(o.safety, &s.safety);
  s.operator_scores = operator_scores;
  return s;
}

// Percent-encodes what would break a Markdown link target.
std::string link_target(const std::string& path) {
  std::string s;
  for (unsigned char c : path) {
    if (std::isalnum(c) || std::string("/._-~").find(static_cast<char>(c)) != std::string::npos) s += static_cast<char>(c);
    else s += fmt::format("%{:02X}", c);
  }
  return s;
}

// The failed trials (any phase not reached) with links to their video, plot and episode.
std::string failed_trials_markdown(const std::vector<deploy::TrialResult>& results, const Opts& o) {
  std::string s;
  for (const auto& r : results) {
    bool failed = false;
    for (const auto& ph : r.phases) failed |= !ph.second;
    if (!failed || !(r.extra.contains("video") || r.extra.contains("plot"))) continue;
    std::string phases, links;
    for (const auto& [name, ok] : r.phases) phases += fmt::format("{}{} {}", phases.empty() ? "" : ", ", name, ok ? "ok" : "failed");
    for (const char* key : {"video", "plot"})
      if (r.extra.contains(key) && r.extra[key].is_string())
        links += fmt::format(" [{}]({})", key, link_target(r.extra[key].get<std::string>()));
    if (r.extra.contains("episode") && r.extra["episode"].is_string())
      links += fmt::format(" [episode]({})", link_target(deploy::relative_to_eval(o.out, r.extra["episode"].get<std::string>())));
    s += fmt::format("- {} trial {} (seed {}): {} —{}\n", r.policy, r.trial, r.seed, phases, links);
  }
  return s.empty() ? "" : "\n## Failed trials\n\n" + s;
}

// results.md / results.csv from the trial files in OUT (with a line per missing trial count).
void write_table(const deploy::Protocol& p, const Opts& o) {
  auto results = deploy::read_trials(o.out, p);
  const size_t want = deploy::all_trials(p).size();
  if (results.size() < want)
    log::warn("{}: {} of {} trials have no result yet; the table counts the {} that do", o.out, want - results.size(), want,
              results.size());
  auto s = deploy::summarize(p, results);
  std::string md = "# " + p.task + ": " + std::to_string(p.trials) + " trials per policy\n\n" + deploy::summary_markdown(s, p.task);
  md += failed_trials_markdown(results, o);
  fs::atomic_write(stdfs::path(o.out) / "results.md", md);
  fs::atomic_write(stdfs::path(o.out) / "results.csv", deploy::summary_csv(s));
  std::printf("%s", md.c_str());
}

// Under mpirun: every rank's trial files (their text) reach rank 0, which writes those it does
// not have, so the ranks need no shared file system. (Videos, plots and --record episodes stay
// where the rank that ran the trial wrote them.)
void collect_ranks_trials(const Comm& comm, const Opts& o, const std::vector<std::pair<std::string, int>>& written) {
  json mine = json::array();
  if (comm.rank() != 0)
    for (const auto& [policy, trial] : written)
      mine.push_back({{"policy", policy}, {"trial", trial}, {"text", fs::read_file(deploy::trial_path(o.out, policy, trial))}});
  const auto all = comm.gather(mine.dump());
  for (size_t r = 1; r < all.size(); ++r)
    for (const auto& t : json::parse(all[r])) {
      const stdfs::path f = deploy::trial_path(o.out, t.at("policy").get<std::string>(), t.at("trial").get<int>());
      const std::string text = t.at("text").get<std::string>();
      if (stdfs::exists(f) && fs::read_file(f) == text) continue;  // a shared file system: already there
      fs::make_dirs(f.parent_path());
      fs::atomic_write(f, text);
    }
}

// dq eval --merge: the shards' trial files joined into OUT, then the table; no trial runs.
int run_merge(const deploy::Protocol& p, const Opts& o) {
  fs::make_dirs(o.out);
  std::vector<stdfs::path> shards(o.merge.begin(), o.merge.end());
  const int copied = deploy::merge_trials(o.out, shards, p);
  std::vector<InputRecord> inputs = {{"protocol", o.protocol, sha256_file(o.protocol)}};
  for (const auto& sh : shards) inputs.push_back({"shard", sh.string(), ""});
  write_provenance(o.out, inputs, {{"merged_trials", copied}});
  log::info("merged {} trial files from {} shard folders into {}", copied, shards.size(), o.out);
  write_table(p, o);
  return 0;
}

// Trials already in OUT recorded with other DDIM steps or cameras than this run's would be mixed
// into one table row: one warning per policy.
void warn_if_mixed(const deploy::Protocol& p, const std::vector<deploy::TrialPlan>& plans, const std::string& out) {
  const auto done = deploy::read_trials(out, p);
  for (size_t k = 0; k < p.policies.size(); ++k)
    for (const auto& r : done) {
      if (r.policy != p.policies[k].name) continue;
      const json want_res = {plans[k].res.width, plans[k].res.height};
      const bool steps_differ = r.extra.contains("inference_steps") && r.extra["inference_steps"] != plans[k].steps_used;
      const bool res_differ = r.extra.contains("cameras") && r.extra["cameras"].value("resolution", want_res) != want_res;
      if (!steps_differ && !res_differ) continue;
      log::warn("{}: recorded with {} DDIM steps at {}, this run uses {} at {}x{}; results.md mixes them (use another --out "
                "to keep them apart)",
                deploy::trial_path(out, r.policy, r.trial).string(), r.extra.value("inference_steps", json(0)).dump(),
                r.extra.contains("cameras") ? r.extra["cameras"].value("resolution", json()).dump() : "?", plans[k].steps_used,
                plans[k].res.width, plans[k].res.height);
      break;  // one warning per policy
    }
}

// A real rig: one trial at a time; the operator sets the scene, starts the trial, and scores its
// phases. The devices are connected once first, with the calibration the trials use, so a rig that
// does not answer, or a calibration that lacks one of its cameras, fails before any prompt.
void run_on_rig(const deploy::Protocol& p, const Opts& o, const std::vector<deploy::TrialPlan>& plans,
                deploy::TrialSetup setup, const std::vector<std::pair<int, int>>& todo, const std::vector<bool>& first,
                Progress& prog) {
  {
    hw::RealBackendOptions ro;
    ro.rig = *o.real_rig;
    ro.base_T_cam = setup.base_T_cam;
    ro.calibration = setup.calibration;
    hw::make_real_backend(ro);
  }
  // With a VR controller the arm runs only while its trigger is held, in every trial.
  const std::unique_ptr<DeadManEnable> dead_man = dead_man_of(*o.real_rig);
  if (dead_man) setup.arm_enabled = [&dead_man] { return dead_man->enabled(); };
  deploy::install_signal_handlers();
  for (size_t i = 0; i < todo.size(); ++i) {
    auto [k, t] = todo[i];
    std::string line;
    const bool more = operator_line(fmt::format("trial {} of {} ({}): set the scene for placement {} and press Enter "
                                                "to start (q: stop here; rerun to resume)",
                                                t + 1, p.trials, p.policies[k].name, p.seeds[t]),
                                    &line);
    if (!more || line == "q") {
      log::info("stopped with {} of {} trials to run; the same command resumes", todo.size() - i, todo.size());
      break;
    }
    deploy::reset_stop_request();  // Ctrl-C ends a trial (the arm stops); the next one starts afresh
    deploy::write_trial(o.out, deploy::run_trial(setup, p, p.policies[k], plans[k], t, first[i]));
    prog.advance();
  }
}

int run_eval(const Opts& o) {
  auto p = deploy::load_protocol(o.protocol);
  if (p.backend != "sim" && p.backend != "real")
    throw Error(o.protocol, "backend '" + p.backend + "': sim, or real (with --rig rig.yaml)");
  if (p.backend == "real" && !o.real_rig)
    throw Error(o.protocol, "backend real: give the rig with --rig rig.yaml (a rig with backend: real)");
  if (o.jobs < 1) throw UsageError("--jobs must be >= 1");
  if (o.real_rig && o.jobs > 1) throw UsageError("--jobs: trials on a real rig run one at a time");
  if (o.width < 0 || o.height < 0) throw UsageError("--width / --height must be positive");
  if (!o.merge.empty()) {
    if (!o.shard.empty()) throw UsageError("--merge joins shards; it takes no --shard");
    return run_merge(p, o);
  }
  const deploy::Shard shard = o.shard.empty() ? deploy::Shard{} : deploy::parse_shard(o.shard);
  // Under mpirun the ranks share the missing trials; rank 0 writes the run's files and the table.
  const Comm& comm = Comm::world();
  const bool distributed = comm.distributed(), writer = comm.rank() == 0;
  if (distributed) {
    if (o.jobs > 1) throw UsageError("--jobs with mpirun: the ranks are the parallel processes (use -np)");
    if (o.real_rig) throw UsageError("mpirun: trials on a real rig run one at a time");
    if (!shard.all()) throw UsageError("--shard with mpirun: use one or the other");
    if (!writer) log::set_level(log::Level::kQuiet);
  }
  for (const auto& pol : p.policies) {
    if (!stdfs::exists(stdfs::path(pol.ckpt) / "run.json")) throw Error(pol.ckpt, "policy '" + pol.name + "': not a dq train run");
    read_sealed_run(pol.ckpt);  // sealed and its weights intact (core/run_seal.h), before any trial
  }
  const auto plans = deploy::plan_trials(p, o.protocol, o.width, o.height, o.inference_steps, o.video);
  deploy::TrialSetup setup = trial_setup(o);
  std::vector<InputRecord> inputs = {{"protocol", o.protocol, sha256_file(o.protocol)}};
  for (const auto& pol : p.policies)
    inputs.push_back({"checkpoint", pol.ckpt, sha256_file((stdfs::path(pol.ckpt) / "policy.safetensors").string()), {{"name", pol.name}}});
  // What is left to run: this shard's trials (all of them without --shard) whose file is
  // missing, as rank 0 sees the output folder; every rank then takes its share of that list.
  std::vector<std::pair<int, int>> todo;  // (policy index, trial)
  size_t mine_total = 0;
  {
    std::string list;
    if (writer) {
      fs::make_dirs(o.out);
      write_provenance(o.out, inputs, shard.all() ? json::object() : json{{"shard", o.shard}});
      const auto share = deploy::take_share(deploy::all_trials(p), shard.index, shard.count);
      mine_total = share.size();
      json l = json::array();
      for (const auto& [k, t] : share)
        if (!stdfs::exists(deploy::trial_path(o.out, p.policies[k].name, t))) l.push_back({k, t});
      if (l.size() < share.size()) log::info("resuming: {} trials done, {} to run", share.size() - l.size(), l.size());
      list = l.dump();
    }
    comm.broadcast(list);
    for (const auto& kt : json::parse(list)) todo.push_back({kt[0].get<int>(), kt[1].get<int>()});
  }
  if (distributed) {
    fs::make_dirs(o.out);
    todo = deploy::take_share(todo, comm.rank(), comm.size());
    log::info("{} ranks: rank 0 runs {} trials (progress below), the others theirs", comm.size(), todo.size());
  }
  std::vector<std::pair<std::string, int>> mine_written;  // (policy, trial) this process wrote
  if (writer && !todo.empty()) warn_if_mixed(p, plans, o.out);
  // The camera warning once per policy: by the trial that runs first for it.
  std::vector<bool> first(todo.size(), false);
  {
    std::vector<bool> seen(p.policies.size(), false);
    for (size_t i = 0; i < todo.size(); ++i)
      if (!seen[todo[i].first]) first[i] = seen[todo[i].first] = true;
  }
  Progress prog("eval", static_cast<int64_t>(todo.size()), "trials");
  if (o.real_rig) {
    run_on_rig(p, o, plans, setup, todo, first, prog);
  } else if (o.jobs == 1 || todo.size() <= 1) {
    deploy::install_signal_handlers();
    for (size_t i = 0; i < todo.size(); ++i) {
      auto [k, t] = todo[i];
      deploy::write_trial(o.out, deploy::run_trial(setup, p, p.policies[k], plans[k], t, first[i]));
      mine_written.push_back({p.policies[k].name, t});
      prog.advance();
    }
  } else {
    // Worker processes, each with its own simulator and renderer; a trial's JSON is its result.
    const int failed = run_in_processes(
        std::min<int>(o.jobs, static_cast<int>(todo.size())), todo.size(),
        [&](size_t i) {
          deploy::write_trial(o.out, deploy::run_trial(setup, p, p.policies[todo[i].first], plans[todo[i].first],
                                                       todo[i].second, first[i]));
          return std::string();
        },
        [&](size_t, const std::string&) { prog.advance(); });
    if (failed) throw Error(o.out, fmt::format("{} worker processes failed; rerun to resume the missing trials", failed));
  }
  prog.finish();
  if (distributed) collect_ranks_trials(comm, o, mine_written);
  if (!writer) return 0;
  if (!o.record.empty())
    for (size_t k = 0; k < p.policies.size(); ++k) {
      const stdfs::path ds = stdfs::path(o.record) / p.policies[k].name;
      if (!stdfs::is_directory(ds)) continue;
      episode::Dataset::write_index(ds);
      write_provenance(ds.string(), {inputs[0], inputs[k + 1]}, {{"policy", p.policies[k].name}});
    }
  if (!shard.all()) {
    log::info("shard {}/{}: {} of the protocol's {} trials are this shard's; join the shards with dq eval {} --out DIR --merge "
              "SHARD_DIRS...",
              shard.index, shard.count, mine_total, deploy::all_trials(p).size(), o.protocol);
    return 0;
  }
  write_table(p, o);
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
          "replan_every, inference (sync | async), realtime, inference_steps}], backend (sim). Inference is\n"
          "sync by default (deterministic trials: the simulated clock pauses while the policy runs); async\n"
          "runs it on its own thread with the cell paced in real time, so results then depend on machine\n"
          "speed and load. Each policy's cameras run at its training resolution unless --width/--height\n"
          "are given; a warning names cameras that differ from the training data's.\n"
          "--record DIR saves every trial as an episode, DIR/<policy>/ep_<trial> (one dataset per policy).\n"
          "--video writes OUT/videos/<policy>/trial_<k>.mp4 (H.264, plays in browsers; --video-format av1\n"
          "or png for AV1 or a PNG strip) and trial_<k>_plot.png (top view of the TCP path against the\n"
          "demonstrations, the task's objects, the hand code over time); results.md links the failed\n"
          "trials' videos and plots.\n"
          "--rig rig.yaml with backend: real (or a protocol with backend: real) runs the trials on the rig:\n"
          "before each trial the operator sets the scene and presses Enter (q stops; the same command\n"
          "resumes), the policy runs for max_steps ticks (Ctrl-C ends the trial early, the arm stopped),\n"
          "and the operator answers y/n per phase on stdin; the trial JSONs and the table are the same.\n"
          "A rig with a VR controller (vr: webxr) runs every trial hold-to-run: the arm moves only while\n"
          "the controller's trigger is held (paused ticks count toward max_steps).\n"
          "Across processes and machines: under mpirun the ranks share the missing trials and rank 0\n"
          "collects every rank's trial files (over MPI: no shared file system needed for the table) and\n"
          "writes the table; --shard K/N runs one share of a job array and --merge joins the shards'\n"
          "folders. One process, N ranks and N shards write the same trial files.",
          {"dq eval protocols/pick_place.yaml --out out/eval --jobs 2",
           "mpirun -np 4 dq eval protocols/pick_place.yaml --out out/eval",
           "dq eval protocols/pick_place.yaml --out out/eval_$SLURM_ARRAY_TASK_ID --shard $SLURM_ARRAY_TASK_ID/8  "
           "# then: dq eval protocols/pick_place.yaml --out out/eval --merge out/eval_*",
           "dq eval protocols/pick_place.yaml --out out/eval --record out/eval_rollouts --video --inference-steps 8"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("protocol", o->protocol, "Protocol YAML")->required();
            app.add_option("-o,--out", o->out, "Output folder (resumed if it holds trials)")->required();
            app.add_option("-j,--jobs", o->jobs, "Parallel trial processes")->capture_default_str();
            app.add_option("--width", o->width, "Simulated camera width (default: each policy's training resolution, else 320)");
            app.add_option("--height", o->height, "Simulated camera height (default: each policy's training resolution, else 240)");
            app.add_flag("--no-egl", o->no_egl, "Ray-cast the simulated cameras");
            app.add_option("--calib", o->calib,
                           "Calibration folder (dq calibrate solve): the policies' clouds use its extrinsics instead "
                           "of the simulator's true ones");
            app.add_option("--rig", o->rig,
                           "Rig description (rig.yaml): its calibration is the default --calib; with backend: real the "
                           "trials run on the rig, one at a time, and the operator scores each phase (y/n)");
            app.add_option("--record", o->record, "Save every trial as an episode under DIR/<policy>/ (one dataset per policy)");
            app.add_option("--shard", o->shard,
                           "K/N: run only shard K (0-based) of N of the protocol's trials, for job arrays (Slurm, GNU "
                           "parallel); no table is written; join the shards' folders with --merge");
            app.add_option("--merge", o->merge,
                           "Shard output folders to join into --out (their trial files, videos and plots); runs no trial, "
                           "writes results.md / results.csv")
                ->expected(1, -1);
            app.add_flag("--video", o->video, "Write a video (MP4, or PNG strip) and a plot per trial under OUT/videos/<policy>/");
            auto* vfmt = app.add_option("--video-format", o->video_format, "--video as h264 (MP4 avc1, default), av1 (MP4 av01) or png (strip)");
            auto* steps = app.add_option("--inference-steps", o->inference_steps,
                                         "DDIM steps per prediction for every policy (overrides the protocol's "
                                         "inference_steps; default: the protocol's, else the trained value)");
            return [o, steps, vfmt] {
              if (vfmt->count()) o->video_codec = exports::parse_video_codec(o->video_format);
              if (vfmt->count() && !o->video) throw UsageError("--video-format applies to --video (add --video, or drop it)");
              if (steps->count() && o->inference_steps < 0) throw UsageError("--inference-steps must be >= 0 (0: the trained value)");
              if (!o->rig.empty()) {
                const hw::Rig rig = load_drivable_rig(o->rig, "dq eval", /*real_ok=*/true);
                if (o->calib.empty()) o->calib = rig.calibration;
                if (rig.backend == "real") o->real_rig = rig;
                o->safety = rig.safety;
              }
              // Under mpirun an error on one rank would leave the others waiting in a collective
              // call: report it with the rank and end the whole job.
              const Comm& comm = Comm::world();
              try {
                return run_eval(*o);
              } catch (const std::exception& e) {
                if (!comm.distributed()) throw;
                std::fprintf(stderr, "%s: error: rank %d of %d: %s\n", log::prefix().c_str(), comm.rank(), comm.size(), e.what());
                std::fflush(stderr);
                comm.abort(1);
              }
            };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
