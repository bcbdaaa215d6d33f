// dq deploy: run a trained policy on a robot backend (the MuJoCo cell), or replay a recorded
// episode through it offline.
#include <cstdio>
#include <memory>

#include <fmt/format.h>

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
#include "deploy/control_loop.h"

namespace dq::cli {
namespace {

namespace stdfs = std::filesystem;

struct Opts {
  std::string backend = "sim", task, ckpt, record, replay, out;
  uint64_t seed = 0;
  int steps = 300, replan = 4, width = 320, height = 240;
  std::string ensemble = "new";
  // Defaults: async inference with real-time pacing, as on a robot that does not wait for the
  // policy; --inference sync (deterministic; the simulated clock pauses during inference) for
  // reproducible rollouts. --realtime / --no-realtime override the pacing (default: on iff async).
  std::string inference = "async";
  bool realtime = false, no_realtime = false;
  double act_k = 0.01, hato_tau = 0.5, watchdog = 10;
  bool no_egl = false;
};

int replay(const Opts& o, deploy::PolicyRunner& runner) {
  auto ep = episode::Episode::open(o.replay);
  Rng rng(o.seed);
  double pos_err = 0, rot_err = 0, hand_err = 0;
  int64_t n = 0, n_code = 0, code_ok = 0;
  const int H = runner.horizon();
  // Recorded hand codes (dq reindex labels), to score the executed code of code schemes.
  std::vector<double> labels;
  if (episode::has_derived(ep, "hand_index")) labels = npy::to_doubles(npy::parse(episode::read_derived(ep, "hand_index"), "hand_index"), "hand_index");
  Progress prog("replay", (ep.num_frames() + o.replan - 1) / o.replan, "predictions");
  for (int64_t i = 0; i < ep.num_frames(); i += o.replan) {
    std::vector<episode::CameraFrame> frames(ep.meta().cameras.size());
    for (size_t c = 0; c < frames.size(); ++c) frames[c] = ep.images(i, static_cast<int>(c));
    deploy::DecodedChunk chunk;
    runner.predict(frames, ep.meta().cameras, rng, &chunk);
    for (int h = 0; h < o.replan && h < H && i + h < ep.num_frames(); ++h) {
      const auto& rec = ep.frame(i + h);
      std::array<double, 7> tcp;
      std::array<double, 6> hand;
      int code;
      runner.to_command(&chunk.values[static_cast<size_t>(h) * runner.ensemble_dim()], &tcp, &hand, &code);
      pos_err += std::sqrt(std::pow(tcp[0] - rec.action_tcp[0], 2) + std::pow(tcp[1] - rec.action_tcp[1], 2) +
                           std::pow(tcp[2] - rec.action_tcp[2], 2));
      rot_err += geom::rotation_angle(geom::quat_to_matrix({tcp[3], tcp[4], tcp[5], tcp[6]}),
                                      geom::quat_to_matrix({rec.action_tcp[3], rec.action_tcp[4], rec.action_tcp[5], rec.action_tcp[6]}));
      double he = 0;
      for (int j = 0; j < 6; ++j) he += std::abs(hand[j] - rec.action_hand[j]);
      hand_err += he / 6;
      ++n;
      if (code >= 0 && !labels.empty()) {
        ++n_code;
        code_ok += static_cast<int>(labels[static_cast<size_t>(i + h)]) == code;
      }
    }
    prog.advance();
  }
  prog.finish();
  if (n == 0) throw Error(o.replay, "episode has no frames");
  nlohmann::json j = {{"episode", o.replay}, {"ckpt", o.ckpt}, {"actions_compared", n},
                      {"tcp_position_error_mm", 1000 * pos_err / n}, {"tcp_rotation_error_deg", rot_err / n * 180 / M_PI},
                      {"hand_joint_error_rad", hand_err / n}, {"replan_every", o.replan}};
  if (n_code) j["hand_code_accuracy"] = static_cast<double>(code_ok) / n_code;
  std::printf("replay %s: %lld actions: TCP position error %.1f mm, rotation error %.2f deg, hand joint error %.3f rad\n",
              o.replay.c_str(), static_cast<long long>(n), 1000 * pos_err / n, rot_err / n * 180 / M_PI, hand_err / n);
  if (n_code) std::printf("hand code accuracy %.1f%% (%lld of %lld steps equal the episode's re-indexed label)\n",
                          100.0 * code_ok / n_code, static_cast<long long>(code_ok), static_cast<long long>(n_code));
  if (!o.out.empty()) {
    fs::make_dirs(o.out);
    fs::atomic_write(stdfs::path(o.out) / "replay_report.json", j.dump(2) + "\n");
    write_provenance(o.out, {{"checkpoint", o.ckpt, sha256_file((stdfs::path(o.ckpt) / "policy.safetensors").string())},
                             {"episode", o.replay, ep.content_hash()}});
  }
  return 0;
}

int run_deploy(const Opts& o) {
  if (o.ckpt.empty()) throw UsageError("--ckpt RUN is required");
  deploy::PolicyRunner runner(o.ckpt);
  if (!o.replay.empty()) return replay(o, runner);
  if (o.backend != "sim") throw UsageError("--backend must be sim (real-hardware drivers are not part of this build)");
  if (o.task.empty()) throw UsageError("--task is required with --backend sim");
  hw::SimBackendOptions so;
  so.task = o.task;
  so.seed = o.seed;
  so.width = o.width;
  so.height = o.height;
  so.allow_egl = !o.no_egl;
  const deploy::InferenceMode mode = deploy::parse_inference_mode(o.inference);
  if (o.realtime && o.no_realtime) throw UsageError("--realtime and --no-realtime exclude each other");
  so.realtime = o.realtime || (mode == deploy::InferenceMode::kAsync && !o.no_realtime);
  if (mode == deploy::InferenceMode::kAsync && !so.realtime)
    log::warn("async inference without real-time pacing: the simulation runs ahead of the policy, so chunks arrive "
              "many ticks late (reported as delay / stale chunks)");
  auto backend = hw::make_sim_backend(so);
  deploy::LoopConfig lc;
  lc.inference = mode;
  lc.replan_every = o.replan;
  lc.ensemble = deploy::parse_ensemble_mode(o.ensemble);
  lc.act_k = o.act_k;
  lc.hato_tau = o.hato_tau;
  lc.max_steps = o.steps;
  lc.watchdog_s = o.watchdog;
  lc.seed = o.seed;
  if (mode == deploy::InferenceMode::kSync && so.realtime)
    log::info("sync inference with real-time pacing: ticks with a policy call overrun their period");
  std::unique_ptr<episode::Writer> rec;
  stdfs::path ep_dir;
  if (!o.record.empty()) {
    fs::make_dirs(o.record);
    ep_dir = stdfs::path(o.record) / episode::Dataset::next_episode_name(o.record);
    episode::Meta m = backend->describe();
    m.extra["policy"] = {{"ckpt", o.ckpt}, {"hand", policy::hand_scheme_name(runner.scheme())}, {"ensemble", o.ensemble},
                         {"replan_every", o.replan},
                         {"inference", o.inference}, {"realtime", so.realtime}};
    rec = std::make_unique<episode::Writer>(ep_dir, m);
  }
  deploy::install_signal_handlers();
  auto rep = deploy::run_loop(*backend, runner, lc, rec.get());
  std::printf("%s\n", rep.summary().c_str());
  if (rec) {
    episode::Annotations a;
    bool all = !rep.phases.empty();
    for (const auto& p : rep.phases) all &= p.success;
    a.outcome = rep.phases.empty() ? "unknown" : all ? "success" : "failure";
    for (auto p : rep.phases) {
      if (p.frame >= rec->frames_written()) p.frame = rec->frames_written() - 1;
      a.phases.push_back(p);
    }
    a.notes = "policy rollout (dq deploy); stopped: " + rep.stop_reason;
    a.extra = {{"loop", rep.to_json()}};
    rec->close(a);
    auto ep = episode::Episode::open(ep_dir);
    std::vector<int32_t> codes(rep.codes.begin(), rep.codes.end());
    if (static_cast<int64_t>(codes.size()) == ep.num_frames())
      episode::write_derived(ep, "executed_code", npy::serialize(npy::from_int32(codes, {static_cast<int64_t>(codes.size())})),
                             {{"producer", "dq deploy"}, {"meaning", "hand code index executed at each tick (-1: raw joints)"}});
    episode::Dataset::write_index(o.record);
    log::info("recorded the rollout as {}", ep_dir.string());
  }
  if (!o.out.empty()) {
    fs::make_dirs(o.out);
    fs::atomic_write(stdfs::path(o.out) / "deploy_report.json", rep.to_json().dump(2) + "\n");
    write_provenance(o.out, {{"checkpoint", o.ckpt, sha256_file((stdfs::path(o.ckpt) / "policy.safetensors").string())}},
                     {{"task", o.task}, {"seed", o.seed}});
  }
  return 0;
}

CommandSpec spec() {
  return {"deploy",
          "Run a trained policy on a robot backend (sim), or replay an episode through it",
          "The control loop at the backend's rate: cameras -> cloud -> policy every --replan ticks ->\n"
          "temporal ensembling (--ensemble new|old|avg|act|hato) -> safety (box clip, per-tick limits,\n"
          "rotation sub-steps of at most pi/16) -> arm TCP + hand command (code: nearest code's hand state;\n"
          "classify: argmax code; raw/separate: joints). Prints per-stage latency (median/p99/max) and\n"
          "every missed deadline. Ctrl-C / SIGTERM stop the arm safely; a watchdog stops it if inference\n"
          "stalls. --record DATASET saves the rollout as an episode. --replay EPISODE feeds a recorded\n"
          "episode's observations to the policy and reports the error against its recorded actions.\n"
          "--inference async (default) runs the policy on its own thread: the control ticks never wait for\n"
          "it, and a chunk that arrives d ticks after its observation is used from its step d on. With the\n"
          "sim backend async implies --realtime (advance() sleeps to each period's boundary, so the robot\n"
          "does not wait for the policy). --inference sync runs the policy inside the tick (deterministic;\n"
          "the simulated clock pauses while it runs), as dq eval does by default.",
          {"dq deploy --backend sim --task pick_place --ckpt out/run --seed 1000 --record out/rollouts",
           "dq deploy --replay sample_data/pick_place/ep_000000 --ckpt out/run"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("--ckpt", o->ckpt, "Run folder of dq train")->required();
            app.add_option("--backend", o->backend, "Robot backend")->capture_default_str();
            app.add_option("--task", o->task, "Simulated task");
            app.add_option("--seed", o->seed, "Object placement (sim) and sampling seed")->capture_default_str();
            app.add_option("--steps", o->steps, "Maximum control ticks")->capture_default_str();
            app.add_option("--replan", o->replan, "Run the policy every N ticks")->capture_default_str();
            app.add_option("--ensemble", o->ensemble, "Temporal ensembling: new, old, avg, act, hato")->capture_default_str();
            app.add_option("--act-k", o->act_k, "act mode weight decay k")->capture_default_str();
            app.add_option("--hato-tau", o->hato_tau, "hato mode decay tau")->capture_default_str();
            app.add_option("--watchdog", o->watchdog, "Seconds of stalled inference before a safe stop")->capture_default_str();
            app.add_option("--record", o->record, "Dataset directory to record the rollout into");
            app.add_option("--replay", o->replay, "Episode to replay offline instead of running a backend");
            app.add_option("--out", o->out, "Folder for the latency / replay report and provenance");
            app.add_option("--width", o->width, "Simulated camera width")->capture_default_str();
            app.add_option("--height", o->height, "Simulated camera height")->capture_default_str();
            app.add_flag("--no-egl", o->no_egl, "Ray-cast the simulated cameras instead of EGL rendering");
            app.add_option("--inference", o->inference, "Policy inference: async (own thread) or sync (inside the tick)")
                ->capture_default_str();
            app.add_flag("--realtime", o->realtime, "Pace the simulated robot to the wall clock (default with async)");
            app.add_flag("--no-realtime", o->no_realtime, "Run the simulation as fast as possible (default with sync)");
            return [o] { return run_deploy(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
