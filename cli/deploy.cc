// dq deploy: run a trained policy on a robot backend (the MuJoCo cell), or replay a recorded
// episode through it offline.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <thread>

#include <fmt/format.h>

#include "calib/check.h"
#include "cli/cloud_dump.h"
#include "cli/rig_args.h"
#include "cli/terminal_keys.h"
#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/geometry.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "deploy/camera_check.h"
#include "deploy/control_loop.h"
#include "deploy/replay.h"
#include "deploy/rollout_record.h"

namespace dq::cli {
namespace {

namespace stdfs = std::filesystem;

struct Opts {
  std::string backend = "sim", rig, task, ckpt, record, replay, out, split, part, oracle, calib;
  std::string dump_clouds;  // --dump-clouds DIR
  std::optional<hw::SafetySpec> safety;  // the rig's (--rig)
  std::optional<hw::Rig> rig_file;       // --rig, read once
  bool seed_given = false, steps_given = false, inference_given = false;
  uint64_t seed = 0;
  int steps = 300, replan = 0;  // 0: the run's deploy.replan_every
  int width = 0, height = 0;  // 0: the policy's training resolution (320x240 for runs without it)
  int inference_steps = 0;    // 0: the trained number of DDIM steps
  std::string ensemble;  // empty: the run's deploy.ensemble
  // Defaults: async inference with real-time pacing, as on a robot that does not wait for the
  // policy; --inference sync (deterministic; the simulated clock pauses during inference) for
  // reproducible rollouts. --realtime / --no-realtime override the pacing (default: on iff async).
  std::string inference = "async";
  bool realtime = false, no_realtime = false;
  double act_k = 0.01, hato_tau = 0.5, watchdog = 10, heartbeat = hw::kDefaultHeartbeatS;
  bool no_egl = false;
};

// --replay EPISODE or --replay DATASET [--split NAME --part train|val].
int replay(const Opts& o, deploy::PolicyRunner& runner) {
  if (o.replan < 1 || o.replan > runner.horizon())
    throw UsageError(fmt::format("--replan must be 1..{} (the policy's horizon)", runner.horizon()));
  const stdfs::path src(o.replay);
  if (!stdfs::exists(src)) throw Error(o.replay, "no such episode or dataset");
  const bool single = stdfs::exists(src / "meta.json");
  if (!o.split.empty() && o.part.empty()) throw UsageError("--split needs --part train|val");
  if (!o.part.empty() && o.part != "train" && o.part != "val")
    throw UsageError("--part must be train or val (got '" + o.part + "')");
  if (single && !o.part.empty()) throw UsageError("--split / --part select episodes of a dataset; " + o.replay + " is one episode");
  std::vector<stdfs::path> dirs;
  std::string fingerprint;
  const std::string split = o.part.empty() ? "" : (o.split.empty() ? "default" : o.split);
  if (single) {
    dirs.push_back(src);
  } else {
    auto ds = episode::Dataset::open(src);
    if (ds.episodes().empty()) throw Error(o.replay, "neither an episode (no meta.json) nor a dataset (no episodes)");
    fingerprint = ds.fingerprint();
    if (split.empty()) {
      for (size_t i = 0; i < ds.episodes().size(); ++i) dirs.push_back(ds.episode_dir(i));
    } else {
      for (const auto& name : ds.split(split, o.part)) dirs.push_back(src / name);
      if (dirs.empty()) throw Error((src / "splits" / (split + ".json")).string(), "part '" + o.part + "' lists no episodes");
    }
  }
  std::vector<episode::Episode> eps;
  int64_t predictions = 0;
  for (const auto& d : dirs) {
    eps.push_back(episode::Episode::open(d));
    predictions += (eps.back().num_frames() + o.replan - 1) / o.replan;
  }
  // The recorded cameras against the training data's (one warning, for the first that differs).
  for (const auto& ep : eps) {
    auto diff = deploy::camera_differences(runner.trained_cameras(), ep.meta().cameras);
    if (diff.empty()) continue;
    log::warn("{} ({})", deploy::camera_warning(diff, o.ckpt), ep.dir().string());
    break;
  }
  // What the run learnt to predict (run.json action_source; runs without it: the commands).
  const std::string action_source = policy::action_target_name(runner.action_target());
  Progress prog("replay", predictions, "predictions");
  std::vector<deploy::ReplayStats> per;
  deploy::ReplayStats all;
  for (const auto& ep : eps) {
    if (ep.num_frames() == 0) {
      if (single) throw Error(o.replay, "episode has no frames");
      log::warn("{}: no frames; skipped", ep.dir().string());
      continue;
    }
    per.push_back(deploy::replay_episode(ep, o.replan, o.seed, runner, [&] { prog.advance(); }));
    all.add(per.back());
  }
  prog.finish();
  if (all.n == 0) throw Error(o.replay, "no frames to compare in any episode");
  if (all.other_labels)
    log::warn("{}: the hand code labels of {} episode(s) come from another quantizer than the run's (their dq reindex "
              "hash differs): hand code accuracy is not scored on them",
              o.replay, all.other_labels);
  nlohmann::json j = {{"ckpt", o.ckpt}, {"replan_every", o.replan}, {"inference_steps", runner.inference_steps()},
                      {"action_source", action_source}};
  all.fill(j);
  if (single) {
    j["episode"] = o.replay;
    std::string hand_part = all.n_grip ? fmt::format("gripper error {:.1f} mm", all.grip_mm())
                                       : fmt::format("hand joint error {:.3f} rad", all.hand_rad());
    std::printf("replay %s: %lld actions: TCP position error %.1f mm, rotation error %.2f deg, %s\n", o.replay.c_str(),
                static_cast<long long>(all.n), all.pos_mm(), all.rot_deg(), hand_part.c_str());
    if (all.n_code)
      std::printf("hand code accuracy %.1f%% (%lld of %lld steps equal the episode's re-indexed label)\n", 100 * all.code_acc(),
                  static_cast<long long>(all.code_ok), static_cast<long long>(all.n_code));
  } else {
    j["dataset"] = o.replay;
    j["split"] = split.empty() ? nlohmann::json(nullptr) : nlohmann::json(split);
    j["part"] = o.part.empty() ? "all" : o.part;
    j["episodes_compared"] = per.size();
    j["episodes"] = nlohmann::json::array();
    for (const auto& e : per) {
      nlohmann::json ej = {{"episode", stdfs::path(e.episode).filename().string()}};
      e.fill(ej);
      j["episodes"].push_back(ej);
    }
    // One screen: every episode when there are few, else the 20 with the largest TCP error.
    std::vector<size_t> shown(per.size());
    for (size_t i = 0; i < per.size(); ++i) shown[i] = i;
    constexpr size_t kRows = 20;
    if (per.size() > kRows) {
      std::partial_sort(shown.begin(), shown.begin() + kRows, shown.end(),
                        [&](size_t a, size_t b) { return per[a].pos_mm() > per[b].pos_mm(); });
      shown.resize(kRows);
      std::sort(shown.begin(), shown.end());
    }
    auto row = [](const std::string& name, const deploy::ReplayStats& r) {
      return fmt::format("{:<16} {:>8} {:>12.1f} {:>13.2f} {:>14.3f} {:>10}\n", name, r.n, r.pos_mm(), r.rot_deg(), r.hand_rad(),
                         r.n_code ? fmt::format("{:.1f}%", 100 * r.code_acc()) : "-");
    };
    std::string t = fmt::format("replay of {} ({} episodes{}) through {}\n", o.replay, per.size(),
                                split.empty() ? "" : ", split " + split + " part " + o.part, o.ckpt);
    t += fmt::format("{:<16} {:>8} {:>12} {:>13} {:>14} {:>10}\n", "episode", "actions", "TCP pos. mm", "TCP rot. deg",
                     "hand joint rad", "code acc.");
    for (size_t i : shown) t += row(stdfs::path(per[i].episode).filename().string(), per[i]);
    if (shown.size() < per.size())
      t += fmt::format("({} of {} episodes shown: those with the largest TCP position error; all in replay_report.json with --out)\n",
                       shown.size(), per.size());
    t += row(fmt::format("mean ({} eps)", per.size()), all);
    t += "(the mean is over all compared actions: episodes weigh by their number of actions)\n";
    std::printf("%s", t.c_str());
  }
  if (!o.out.empty()) {
    fs::make_dirs(o.out);
    fs::atomic_write(stdfs::path(o.out) / "replay_report.json", j.dump(2) + "\n");
    InputRecord data = single ? InputRecord{"episode", o.replay, eps.front().content_hash()}
                              : InputRecord{"dataset", o.replay, fingerprint};
    write_provenance(o.out, {{"checkpoint", o.ckpt, sha256_file((stdfs::path(o.ckpt) / "policy.safetensors").string())}, data});
  }
  return 0;
}

// --oracle EPISODE: the demonstration's own recorded commands through the deploy path (safety
// filter, ensembling, backend) on the same layout; a success here and a failure of a policy
// put the blame on learning, a failure here on the control loop.
int run_oracle(const Opts& o) {
  if (!o.ckpt.empty() || !o.replay.empty()) throw UsageError("--oracle replaces --ckpt and --replay");
  if (o.backend != "sim") throw UsageError("--oracle needs --backend sim");
  auto ep = episode::Episode::open(o.oracle);
  const auto& m = ep.meta();
  if (m.source != "sim" || !m.extra.contains("sim") || !m.extra["sim"].contains("seed"))
    throw Error((ep.dir() / "meta.json").string(), "--oracle needs a simulated demonstration (meta.extra.sim.seed)");
  const int horizon = 16;
  deploy::RecordedActions src(ep, horizon);
  hw::SimBackendOptions so;
  so.task = o.task.empty() ? m.task : o.task;
  so.seed = o.seed_given ? o.seed : m.extra["sim"]["seed"].template get<uint64_t>();
  so.width = o.width > 0 ? o.width : (m.cameras.empty() ? 320 : m.cameras[0].width);
  so.height = o.height > 0 ? o.height : (m.cameras.empty() ? 240 : m.cameras[0].height);
  so.control_hz = m.control_rate_hz;
  so.allow_egl = !o.no_egl;
  const deploy::InferenceMode mode = deploy::parse_inference_mode(o.inference == "async" && !o.inference_given ? "sync" : o.inference);
  so.realtime = o.realtime || (mode == deploy::InferenceMode::kAsync && !o.no_realtime);
  auto backend = hw::make_sim_backend(so);
  deploy::LoopConfig lc;
  lc.inference = mode;
  lc.replan_every = o.replan > 0 ? o.replan : 4;
  if (lc.replan_every > horizon) throw UsageError(fmt::format("--replan must be 1..{}", horizon));
  lc.ensemble = deploy::parse_ensemble_mode(o.ensemble.empty() ? "new" : o.ensemble);
  lc.act_k = o.act_k;
  lc.hato_tau = o.hato_tau;
  lc.max_steps = o.steps_given ? o.steps : static_cast<int>(ep.num_frames()) + 30;
  lc.seed = so.seed;
  deploy::install_signal_handlers();
  auto rep = deploy::run_loop(*backend, src, lc);
  std::printf("oracle %s (seed %llu, %lld recorded frames): %s\n", o.oracle.c_str(),
              static_cast<unsigned long long>(so.seed), static_cast<long long>(ep.num_frames()), rep.summary().c_str());
  if (!o.out.empty()) {
    nlohmann::json j = rep.to_json();
    j["oracle"] = {{"episode", o.oracle}, {"seed", so.seed}, {"frames", ep.num_frames()},
                   {"recorded_outcome", ep.annotations().outcome}};
    fs::make_dirs(o.out);
    fs::atomic_write(stdfs::path(o.out) / "deploy_report.json", j.dump(2) + "\n");
    write_provenance(o.out, {{"episode", o.oracle, ep.content_hash()}}, {{"task", so.task}, {"seed", so.seed}});
  }
  return 0;
}

// On a real rig the arm's enable input. With a VR controller (dead_man) the arm runs only while
// its trigger is held. With a terminal: without a controller the arm is enabled by Enter (the
// constructor waits for it); while it runs Space pauses it (the arm holds, the policy waits) and
// resumes it, and any other key stops it — a key-watcher thread, joined when this is destroyed,
// however the loop ended. Sets lc->enabled accordingly (it refers to this object: keep it alive
// for the loop).
class DeployKeys {
 public:
  DeployKeys(bool real, DeadManEnable* dead_man, deploy::LoopConfig* lc) {
    if (dead_man) lc->enabled = [dead_man] { return dead_man->enabled(); };
    if (!real) return;
    keys_ = std::make_unique<TerminalKeys>();
    if (!keys_->active()) {
      if (!dead_man) log::warn("stdin is not a terminal: the arm runs without an enable key (stop it with Ctrl-C or SIGTERM)");
      return;
    }
    if (dead_man) {
      std::fprintf(stderr, "dq deploy: hold the controller's trigger to run the arm; Space pauses / resumes it, any "
                           "other key stops it (Ctrl-C too)\n");
      lc->enabled = [dead_man, this] { return dead_man->enabled() && !paused_.load(); };
    } else {
      std::fprintf(stderr, "dq deploy: press Enter to enable the arm; while it runs Space pauses / resumes it, any "
                           "other key stops it (Ctrl-C too)\n");
      while (keys_->poll() != '\n') std::this_thread::sleep_for(std::chrono::milliseconds(20));
      lc->enabled = [this] { return !paused_.load(); };
    }
    watch_ = std::thread([this] { watch(); });
  }
  ~DeployKeys() {
    done_ = true;
    if (watch_.joinable()) watch_.join();
  }
  DeployKeys(const DeployKeys&) = delete;
  DeployKeys& operator=(const DeployKeys&) = delete;

 private:
  void watch() {
    while (!done_.load()) {
      const int k = keys_->poll();
      if (k == ' ') {
        paused_ = !paused_.load();
        if (paused_)
          log::info("paused: the arm holds (Space resumes)");
        else
          log::info("resumed: the policy replans from here");
      } else if (k != 0) {
        log::warn("stop key pressed: stopping the arm");
        deploy::request_stop();
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  std::unique_ptr<TerminalKeys> keys_;
  std::atomic<bool> done_{false}, paused_{false};
  std::thread watch_;  // last: started once the members exist
};

int run_deploy(const Opts& o_in) {
  if (!o_in.oracle.empty()) return run_oracle(o_in);
  if (o_in.ckpt.empty()) throw UsageError("--ckpt RUN is required");
  if (o_in.width < 0 || o_in.height < 0) throw UsageError("--width / --height must be positive");
  if (o_in.replan < 0) throw UsageError("--replan must be positive");
  deploy::PolicyRunner runner(o_in.ckpt);
  // Unset run-time options take the run's recommended settings (its config's deploy: section).
  Opts o = o_in;
  if (o.replan == 0) o.replan = runner.deploy_defaults().replan_every;
  if (o.ensemble.empty()) o.ensemble = runner.deploy_defaults().ensemble;
  const int trained_steps = runner.inference_steps();
  try {
    runner.set_inference_steps(o.inference_steps);
  } catch (const UsageError& e) {
    throw UsageError(std::string("--inference-steps: ") + e.what());
  }
  if (o.inference_steps > 0) log::info("{} DDIM steps per prediction (trained config: {})", runner.inference_steps(), trained_steps);
  if (!o.replay.empty() && !o.dump_clouds.empty()) throw UsageError("--dump-clouds writes a run's observations: not with --replay");
  if (!o.replay.empty()) return replay(o, runner);
  if (!o.split.empty() || !o.part.empty()) throw UsageError("--split / --part go with --replay DATASET");
  // --dump-clouds: every observation's cloud as PLY; the folder is made before any device is
  // opened, so an unwritable DIR is refused before the arm moves.
  std::optional<CloudDumper> dumper;
  std::optional<CloudDumpSource> dumping;
  if (!o.dump_clouds.empty()) {
    dumper.emplace(o.dump_clouds, runner.cloud_config().workspace, "dq deploy observation (policy input)");
    dumping.emplace(runner, *dumper);
  }
  const bool real = o.backend == "real";
  if (o.backend != "sim" && !real) throw UsageError(fmt::format("--backend {}: sim, or real through --rig rig.yaml", o.backend));
  if (real && o.rig.empty()) throw UsageError("--backend real needs --rig rig.yaml (its devices)");
  if (!real && o.task.empty()) throw UsageError("--task is required with --backend sim");
  if (real && !o.record.empty() && o.task.empty()) throw UsageError("--record on a real rig needs --task (the rollout's task name)");
  if (!runner.predicts_hand_joints())
    throw Error(o.ckpt, "the policy predicts a 1-D gripper action (trained on a gripper dataset) and the robot's hand "
                        "has 6 joints: score it with dq deploy --replay EPISODE");
  const deploy::Resolution res = deploy::camera_resolution(runner.trained_cameras(), o.width, o.height);
  const CalibrationInUse cal = calibration_in_use(o.calib);
  const deploy::InferenceMode mode = deploy::parse_inference_mode(o.inference);
  if (o.realtime && o.no_realtime) throw UsageError("--realtime and --no-realtime exclude each other");
  std::unique_ptr<hw::Backend> backend;
  std::unique_ptr<DeadManEnable> dead_man;  // a real rig with a VR controller: hold-to-run
  bool realtime = true;
  if (real) {
    // The rig's devices, at the rig's rate and the cameras' own resolution; a robot keeps its own pace.
    if (o.no_realtime) throw UsageError("--no-realtime: a real rig runs at its own pace");
    if (o.width > 0 || o.height > 0) log::warn("--resolution: a real rig's cameras stream at their own resolution");
    hw::RealBackendOptions ro;
    ro.rig = o.rig_file ? *o.rig_file : hw::load_rig(o.rig);
    ro.base_T_cam = cal.base_T_cam;
    ro.calibration = cal.citation;
    backend = hw::make_real_backend(ro);
    dead_man = dead_man_of(ro.rig);
  } else {
    if (res.trained) log::verbose("cameras at {}x{}, the policy's training resolution", res.width, res.height);
    hw::SimBackendOptions so;
    so.task = o.task;
    so.seed = o.seed;
    so.width = res.width;
    so.height = res.height;
    so.allow_egl = !o.no_egl;
    so.base_T_cam = cal.base_T_cam;
    so.calibration = cal.citation;
    so.realtime = realtime = o.realtime || (mode == deploy::InferenceMode::kAsync && !o.no_realtime);
    if (mode == deploy::InferenceMode::kAsync && !so.realtime)
      log::warn("async inference without real-time pacing: the simulation runs ahead of the policy, so chunks arrive "
                "many ticks late (reported as delay / stale chunks)");
    backend = hw::make_sim_backend(so);
  }
  const episode::Meta live = backend->describe();
  const auto cam_diff = deploy::camera_differences(runner.trained_cameras(), live.cameras);
  if (!cam_diff.empty()) log::warn("{}", deploy::camera_warning(cam_diff, o.ckpt));
  deploy::LoopConfig lc;
  lc.inference = mode;
  lc.replan_every = o.replan;
  lc.ensemble = deploy::parse_ensemble_mode(o.ensemble);
  lc.act_k = o.act_k;
  lc.hato_tau = o.hato_tau;
  lc.max_steps = o.steps;
  lc.watchdog_s = o.watchdog;
  lc.heartbeat_s = o.heartbeat;
  apply_safety(o.safety, &lc.safety);
  lc.seed = o.seed;
  if (mode == deploy::InferenceMode::kSync && realtime && !real)
    log::info("sync inference with real-time pacing: ticks with a policy call overrun their period");
  std::unique_ptr<episode::Writer> rec;
  stdfs::path ep_dir;
  if (!o.record.empty()) {
    fs::make_dirs(o.record);
    ep_dir = stdfs::path(o.record) / episode::Dataset::next_episode_name(o.record);
    episode::Meta m = live;
    if (real) m.task = o.task;
    m.extra["policy"] = {{"ckpt", o.ckpt}, {"hand", policy::hand_scheme_name(runner.scheme())}, {"ensemble", o.ensemble},
                         {"replan_every", o.replan}, {"inference", o.inference}, {"realtime", realtime},
                         {"inference_steps", runner.inference_steps()}};
    rec = std::make_unique<episode::Writer>(ep_dir, m);
  }
  deploy::reset_stop_request();  // a stop asked of an earlier loop in this process does not carry over
  const DeployKeys keys(real, dead_man.get(), &lc);
  deploy::install_signal_handlers();
  auto rep = deploy::run_loop(*backend, dumping ? static_cast<deploy::ActionSource&>(*dumping) : runner, lc, rec.get());
  if (dumper) log::info("wrote {} observation clouds to {}", dumper->count(), o.dump_clouds);
  std::printf("%s\n", rep.summary().c_str());
  if (rec) {
    deploy::close_rollout(*rec, rep, "dq deploy", "policy rollout (dq deploy)");
    episode::Dataset::write_index(o.record);
    log::info("recorded the rollout as {}", ep_dir.string());
  }
  if (!o.out.empty()) {
    nlohmann::json j = rep.to_json();
    j["inference_steps"] = runner.inference_steps();
    const int w = real ? live.cameras.front().width : res.width, h = real ? live.cameras.front().height : res.height;
    j["cameras"] = {{"resolution", {w, h}}, {"training_resolution", !real && res.trained}, {"differences", cam_diff}};
    fs::make_dirs(o.out);
    fs::atomic_write(stdfs::path(o.out) / "deploy_report.json", j.dump(2) + "\n");
    write_provenance(o.out, {{"checkpoint", o.ckpt, sha256_file((stdfs::path(o.ckpt) / "policy.safetensors").string())}},
                     {{"task", o.task}, {"seed", o.seed}});
  }
  return 0;
}

CommandSpec spec() {
  return {"deploy",
          "Run a trained policy on a robot backend (sim, or a real rig), or replay an episode through it",
          "The control loop at the backend's rate: cameras -> cloud -> policy every --replan ticks ->\n"
          "temporal ensembling (--ensemble new|old|avg|act|hato) -> safety (box clip, speed limits,\n"
          "rotation sub-steps of at most pi/16) -> arm TCP + hand command (code: nearest code's hand state;\n"
          "classify: argmax code; raw/separate: joints). Prints per-stage latency (median/p99/max) and\n"
          "every missed deadline. Ctrl-C / SIGTERM stop the arm safely; a watchdog stops it if inference\n"
          "stalls, the heartbeat if a tick blocks (--heartbeat). --record DATASET saves the rollout as an\n"
          "episode. --replay EPISODE feeds a recorded\n"
          "episode's observations to the policy and reports the error against its recorded actions;\n"
          "--replay DATASET does so for every episode (or a split's part: --split NAME --part train|val)\n"
          "and prints a table per episode with the mean over all actions. --oracle EPISODE sends a simulated\n"
          "demonstration's own recorded commands through the same loop on its layout: if they complete\n"
          "the task and a policy does not, the policy is at fault, not the control loop.\n"
          "The cameras run at the\n"
          "policy's training resolution unless --width/--height say otherwise, and a warning names any\n"
          "camera whose resolution, intrinsics or pose differ from the training data's.\n"
          "--inference async (default) runs the policy on its own thread: the control ticks never wait for\n"
          "it, and a chunk that arrives d ticks after its observation is used from its step d on. With the\n"
          "sim backend async implies --realtime (advance() sleeps to each period's boundary, so the robot\n"
          "does not wait for the policy). --inference sync runs the policy inside the tick (deterministic;\n"
          "the simulated clock pauses while it runs), as dq eval does by default.\n"
          "--rig rig.yaml with backend: real drives the rig's arm, ROHand and cameras (lib/hw/rig.h; the\n"
          "Flexiv and RealSense drivers only when built with their SDKs) at the rig's control rate,\n"
          "always in real time; a device fault stops the arm and ends the run. A rig\n"
          "with a VR controller (vr: webxr) runs hold-to-run: the controller page is served and the arm\n"
          "moves only while its trigger is held (letting go holds it; a lost stream stops the run). On a\n"
          "terminal, Space pauses / resumes and any other key stops; without a controller Enter enables.",
          {"dq deploy --backend sim --task pick_place --ckpt out/run --seed 1000 --record out/rollouts",
           "dq deploy --replay sample_data/pick_place/ep_000000 --ckpt out/run",
           "dq deploy --oracle sample_data/pick_place/ep_000000 --ensemble act --replan 2",
           "dq deploy --replay sample_data/pick_place --split default --part val --ckpt out/run --out out/replay"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("--ckpt", o->ckpt, "Run folder of dq train (or one of its checkpoints/epoch_N)");
            app.add_option("--oracle", o->oracle,
                           "Instead of a policy, send this simulated demonstration's recorded commands through the "
                           "control loop on its own layout (seed from the episode)");
            auto* backend = app.add_option("--backend", o->backend, "Robot backend")->capture_default_str();
            app.add_option("--rig", o->rig,
                           "Rig description (rig.yaml) instead of --backend: its backend (sim, or real: its devices), and "
                           "its calibration as the default --calib");
            app.add_option("--task", o->task, "Simulated task (sim backend); on a real rig, the recorded rollout's task name");
            auto* seed = app.add_option("--seed", o->seed, "Object placement (sim) and sampling seed")->capture_default_str();
            auto* steps = app.add_option("--steps", o->steps, "Maximum control ticks (--oracle: the episode's frames + 30)")
                              ->capture_default_str();
            app.add_option("--replan", o->replan, "Run the policy every N ticks (default: the run's deploy.replan_every)");
            app.add_option("--ensemble", o->ensemble, "Temporal ensembling: new, old, avg, act, hato (default: the run's deploy.ensemble)");
            app.add_option("--act-k", o->act_k, "act mode weight decay k")->capture_default_str();
            app.add_option("--hato-tau", o->hato_tau, "hato mode decay tau")->capture_default_str();
            app.add_option("--watchdog", o->watchdog, "Seconds of stalled inference before a safe stop")->capture_default_str();
            app.add_option("--heartbeat", o->heartbeat,
                           "Seconds without a control tick (outside inference) before a safe stop; 0: off")
                ->capture_default_str()
                ->check(CLI::Range(0.0, 60.0));
            app.add_option("--record", o->record, "Dataset directory to record the rollout into");
            app.add_option("--replay", o->replay, "Episode or dataset to replay offline instead of running a backend");
            app.add_option("--split", o->split, "With --replay DATASET: the split (dq data split --name; default: default)");
            app.add_option("--part", o->part, "With --replay DATASET: the split's part, train or val (default: every episode)");
            app.add_option("--out", o->out, "Folder for the latency / replay report and provenance");
            app.add_option("--dump-clouds", o->dump_clouds,
                           "Write every observation's input cloud (cropped, voxelised, base frame, with colours) as "
                           "DIR/obs_<tick>.ply, with DIR/workspace_box.ply and DIR/clouds.json");
            app.add_option("--width", o->width, "Simulated camera width (default: the policy's training resolution, else 320)");
            app.add_option("--height", o->height, "Simulated camera height (default: the policy's training resolution, else 240)");
            app.add_option("--inference-steps", o->inference_steps,
                           "DDIM steps per prediction (1 .. the trained timesteps; default 0: the trained config's)")
                ->capture_default_str();
            app.add_flag("--no-egl", o->no_egl, "Ray-cast the simulated cameras instead of EGL rendering");
            app.add_option("--calib", o->calib,
                           "Calibration folder (dq calibrate solve): the policy's clouds use its extrinsics instead "
                           "of the simulator's true ones (and --record cites it)");
            auto* inference =
                app.add_option("--inference", o->inference,
                               "Policy inference: async (own thread) or sync (inside the tick; the --oracle default)")
                    ->capture_default_str();
            app.add_flag("--realtime", o->realtime, "Pace the simulated robot to the wall clock (default with async)");
            app.add_flag("--no-realtime", o->no_realtime, "Run the simulation as fast as possible (default with sync)");
            return [o, seed, steps, inference, backend] {
              if (!o->rig.empty()) {
                if (backend->count() > 0) throw UsageError("give either --backend or --rig, not both");
                const hw::Rig rig = load_drivable_rig(o->rig, "dq deploy", /*real_ok=*/true);
                o->backend = rig.backend;
                if (o->calib.empty()) o->calib = rig.calibration;
                o->safety = rig.safety;
                o->rig_file = rig;
              }
              o->seed_given = seed->count() > 0;
              o->steps_given = steps->count() > 0;
              o->inference_given = inference->count() > 0;
              return run_deploy(*o);
            };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
