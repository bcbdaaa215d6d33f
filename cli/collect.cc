// dq collect: record demonstrations. --backend sim runs the MuJoCo cell with the scripted
// operator (the only backend available without the hardware).

#include <cerrno>
#include <ctime>
#include <filesystem>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <unistd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "calib/check.h"
#include "cli/rig_args.h"
#include "cli/terminal_keys.h"
#include "cli/command.h"
#include "exports/video.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/process_pool.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "data_formats/episode.h"
#include "deploy/control_loop.h"
#include "hw/backend.h"
#include "hw/glove.h"
#include "hw/hand_retarget.h"
#include "hw/teleop_session.h"
#include "hw/xr_server.h"
#include "sim/episode_runner.h"
#include "sim/task.h"

namespace dq::cli {
namespace {

namespace stdfs = std::filesystem;

struct Opts {
  std::string backend, rig, task, op = "scripted", out, calib;  // backend "": sim (or the rig's)
  int episodes = 1, jobs = 1, width = 640, height = 480, png_level = 1;
  uint64_t seed = 0;
  double control_hz = 10, time_limit = 0, session_seconds = 0;
  bool video = false, wrist = false, raycast = false, no_images = false;
  bool episodes_given = false;
  std::string who = "operator";  // real rig: the person teleoperating (meta.json operator)
};

struct EpisodeJob {
  int index;
  uint64_t seed;
  std::string name;
};

struct Outcome {
  std::string name, outcome;
  int64_t frames = 0;
  std::vector<bool> phases;
};

Outcome record_one(const Opts& o, const EpisodeJob& job, bool parallel_encode) {
  sim::EpisodeConfig cfg;
  cfg.task = o.task;
  cfg.seed = job.seed;
  cfg.control_hz = o.control_hz;
  cfg.width = o.width;
  cfg.height = o.height;
  cfg.wrist_camera = o.wrist;
  cfg.render = !o.no_images;
  cfg.allow_egl = !o.raycast;
  cfg.time_limit = o.time_limit;
  cfg.hand = sim::parse_hand_style(o.op);
  sim::EpisodeRunner runner(cfg);
  episode::Meta meta = runner.meta();
  meta.start_time_unix = static_cast<double>(std::time(nullptr));
  if (!o.calib.empty()) {
    // Record the extrinsics a calibration gives (a real rig knows no others), and cite it.
    const calib::Calibration cal = calib::load_calibration(o.calib);
    const auto ext = calib::fixed_extrinsics(cal);
    for (auto& ci : meta.cameras) {
      auto it = ext.find(ci.name);
      if (it != ext.end()) ci.base_T_cam = it->second;
      else if (!cal.by_name(ci.name) || cal.by_name(ci.name)->mount == "fixed")
        throw Error(o.calib, fmt::format("the calibration has no extrinsics for camera '{}'", ci.name));
    }
    meta.extra["calibration"] = calib::citation(cal);
  }
  episode::WriterOptions wo;
  wo.png_compression = o.png_level;
  wo.encode_in_parallel = parallel_encode;
  episode::Writer writer(stdfs::path(o.out) / job.name, meta, wo);
  std::unique_ptr<exports::VideoSink> video;
  if (o.video && cfg.render) {
    fs::make_dirs(stdfs::path(o.out) / "videos");
    video = std::make_unique<exports::VideoSink>(stdfs::path(o.out) / "videos" / job.name, o.control_hz);
  }
  auto res = runner.run([&](const episode::Frame& f, const std::vector<episode::CameraFrame>& images) {
    writer.append(f, images);
    if (video) video->add(images);
  });
  writer.close(runner.annotations(res));
  if (video) video->finish();
  Outcome out{job.name, res.outcome, res.frames, {}};
  for (auto& p : res.phases) out.phases.push_back(p.success);
  return out;
}

std::string encode(const Outcome& r) {
  std::string ph;
  for (bool b : r.phases) ph += b ? '1' : '0';
  return fmt::format("{} {} {} {}", r.name, r.outcome, r.frames, ph.empty() ? "-" : ph);
}

Outcome decode(const std::string& line) {
  Outcome r;
  char name[256], outcome[64], ph[64];
  long long frames = 0;
  if (std::sscanf(line.c_str(), "%255s %63s %lld %63s", name, outcome, &frames, ph) == 4) {
    r.name = name;
    r.outcome = outcome;
    r.frames = frames;
    if (std::string(ph) != "-")
      for (char c : std::string(ph)) r.phases.push_back(c == '1');
  }
  return r;
}

// ---- the real rig: teleoperated recording (hw/teleop_session.h) ---------------------------

// The operator's keys: s start, y / Enter success, n failure, d discard, q quit.
hw::TeleopKey episode_key(char c) {
  switch (c) {
    case 's': return hw::TeleopKey::kStart;
    case 'y': case '\n': return hw::TeleopKey::kSuccess;
    case 'n': return hw::TeleopKey::kFailure;
    case 'd': return hw::TeleopKey::kDiscard;
    case 'q': return hw::TeleopKey::kQuit;
    default: return hw::TeleopKey::kNone;
  }
}

int run_collect_real(const Opts& o, const hw::Rig& rig) {
  if (rig.vr && rig.spacemouse)
    throw Error(rig.path, "vr and spacemouse: a recording takes the arm from one input; keep one of them in this rig file");
  if (!rig.spacemouse && (!rig.vr || rig.vr->driver != "webxr"))
    throw Error(rig.path, "a teleoperated recording needs an arm input: the VR controller (vr: {driver: webxr, port: 8443}) "
                          "or a SpaceMouse (spacemouse: {driver: spnav})");
  if (rig.spacemouse && !rig.glove)
    throw Error(rig.path, "spacemouse: the hand then needs the glove (glove: {driver: gforce, ...}); hand tracking comes "
                          "with the VR headset");
  // SIGINT / SIGTERM as in dq deploy, from here on: the arm stopped, the episode being recorded
  // closed (aborted, valid), the session ended (TeleopOptions::stop_requested).
  deploy::reset_stop_request();
  deploy::install_signal_handlers();
  hw::RealBackendOptions ro;
  ro.rig = rig;
  const CalibrationInUse cal = calibration_in_use(o.calib);
  ro.base_T_cam = cal.base_T_cam;
  ro.calibration = cal.citation;
  // The hand's input: the glove through its operator calibration, or the headset's hand tracking.
  std::unique_ptr<hw::Glove> glove;
  std::unique_ptr<hw::GloveMapper> mapper;
  hw::HandRetargeter retarget;
  if (rig.glove) {
    if (rig.glove->calibration.empty())
      throw Error(rig.path, "glove: 'calibration' missing (record one with dq rig calibrate-glove)");
    mapper = std::make_unique<hw::GloveMapper>(hw::GloveCalibration::load(rig.glove->calibration));
    glove = std::make_unique<hw::Glove>(rig.glove->port);
  }
  // A glove streams ~100 frames a second: none for kGloveSilentS is a glove that hung (the port still
  // open, so no read error comes) — the session stops the arm. One hand-tracking frame that cannot be
  // a hand keeps the last targets; kBadHandFrames in a row (~1 s at the page's rate) end the session.
  constexpr double kGloveSilentS = 0.5;
  constexpr int kBadHandFrames = 30;
  double first_glove_s = -1, last_glove_s = -1;
  int bad_hand_frames = 0;
  const std::string glove_port = rig.glove ? rig.glove->port : "";
  hw::HandInput hand = [&](const hw::XrFrame* xf, std::array<double, episode::kHandDof>* q) {
    if (glove) {  // the newest frame that arrived since the last tick
      hw::GloveFrame f, newest;
      bool any = false;
      while (glove->read(&f, 0.0)) newest = f, any = true;
      const double now = hw::xr_clock_s();
      if (first_glove_s < 0) first_glove_s = now;
      if (any) last_glove_s = now;
      // Before its first frame the glove has 2 s to start streaming.
      if (last_glove_s < 0 ? !(now - first_glove_s <= 2.0) : !(now - last_glove_s <= kGloveSilentS))
        throw Error(glove_port, fmt::format("no frame from the glove for {:.1f} s: it went silent (hung firmware or USB "
                                            "link?)",
                                            now - (last_glove_s < 0 ? first_glove_s : last_glove_s)));
      if (any) *q = mapper->map(newest);
      return any;
    }
    if (xf && xf->hand) {
      try {
        *q = retarget.retarget(*xf->hand).q;
        bad_hand_frames = 0;
        return true;
      } catch (const Error& e) {
        if (++bad_hand_frames >= kBadHandFrames) throw;
        if (bad_hand_frames == 1) log::warn("hand tracking: {} (the hand holds its targets)", e.what());
        retarget.reset();
        return false;
      }
    }
    return false;
  };
  auto backend = hw::make_real_backend(ro);
  // The arm's input: the SpaceMouse (velocity mode) or the VR controller (its page served here).
  std::unique_ptr<hw::XrServer> xr;
  std::unique_ptr<hw::SpaceMouse> mouse;
  std::unique_ptr<hw::ArmInput> arm;
  if (rig.spacemouse) {
    mouse = std::make_unique<hw::SpaceMouse>(rig.spacemouse->port);
    hw::SpaceMouseTeleopConfig mc;
    apply_safety(rig.safety, &mc);
    apply_base_R(*rig.spacemouse, &mc.base_R_dev);
    if (rig.safety) mc.max_speed = std::min(mc.max_speed, rig.safety->max_speed);
    arm = hw::make_spacemouse_arm_input(*mouse, mc);
    log::info("SpaceMouse {}(protocol v{}): the puck moves the arm (full deflection {} m/s), the left button pauses it, "
              "the right button starts an episode and ends it as a success",
              mouse->device_name().empty() ? "" : "'" + mouse->device_name() + "' ", mouse->protocol(), mc.max_speed);
  } else {
    hw::XrServerOptions xo;
    xo.port = vr_port(rig);
    xo.hosts = rig.vr->hosts;
    xr = std::make_unique<hw::XrServer>(xo);
    hw::XrTeleopConfig tc;
    apply_safety(rig.safety, &tc);
    apply_base_R(*rig.vr, &tc.base_R_xr);
    tc.scale = rig.vr->scale;
    if (rig.safety) tc.max_speed = rig.safety->max_speed;
    arm = hw::make_xr_arm_input(*xr, tc);
    log::info("teleop page on {} (127.0.0.1 only): on the Quest, adb reverse tcp:{} tcp:{}, then open the pairing URL "
              "above (or that page, and enter the code)",
              xr->url(), xr->port(), xr->port());
    log::info("controller: A starts an episode and ends it as a success, B as a failure, squeeze pauses");
  }
  TerminalKeys keys;
  hw::TeleopOptions to;
  to.task = o.task;
  to.operator_name = o.who;
  to.out = o.out;
  to.episodes = o.episodes_given ? o.episodes : 0;
  if (o.time_limit > 0) to.max_episode_s = o.time_limit;
  to.max_session_s = o.session_seconds;
  to.keys = [&] { return episode_key(keys.poll()); };
  const bool tty = isatty(STDERR_FILENO);
  to.status = [&](const std::string& line) {
    if (tty) std::fprintf(stderr, "\r%s\x1b[K", line.c_str());
  };
  to.extra = {{"rig", rig.path}};
  if (keys.active()) log::info("keys: s start, y/Enter success, n failure, d discard, q quit");
  to.stop_requested = [] { return deploy::stop_requested(); };
  const hw::TeleopReport rep = hw::run_teleop_session(*backend, *arm, hand, to);
  if (rep.stop == "stop requested (signal)") log::warn("stop requested (SIGINT / SIGTERM): the arm was stopped");
  if (tty) std::fprintf(stderr, "\n");
  nlohmann::json summary = {{"task", o.task},         {"episodes", rep.episodes}, {"success", rep.succeeded},
                            {"failure", rep.failed},  {"aborted", rep.aborted},   {"backend", "real"},
                            {"rig", rig.path},        {"operator", o.who},        {"stop", rep.stop},
                            {"control_hz", rig.control_hz}};
  write_provenance(o.out, {}, {{"collect", summary}});
  log::info("{}: {} episode(s) recorded ({} success, {} failure, {} aborted); {} ticks, {} missed deadlines", o.out,
            rep.recorded, rep.succeeded, rep.failed, rep.aborted, rep.ticks, rep.missed_deadlines);
  if (!rep.error.empty())
    throw Error(fmt::format("stopped the arm: {} ({} episode(s) kept in {})", rep.error, rep.recorded, o.out));
  return kExitOk;
}

int run_collect(const Opts& o) {
  if (o.backend == "real") throw UsageError("--backend real needs --rig rig.yaml (its devices)");
  if (o.backend != "sim" && !o.backend.empty())
    throw UsageError(fmt::format("--backend {}: sim, or real through --rig rig.yaml", o.backend));
  if (!(o.control_hz >= 10 && o.control_hz <= 20))
    throw UsageError(fmt::format("control rate {} Hz: the recording rate must be 10-20 Hz", o.control_hz));
  sim::parse_hand_style(o.op);  // validates --operator (UsageError names the styles)
  auto probe = sim::make_task(o.task);  // validates the name (UsageError lists the tasks)
  if (probe->script().name.empty())
    throw UsageError(fmt::format("{}: task '{}' has no scripted operator (add operator: to the task file; "
                                 "without one it can be evaluated or recorded on a real rig)",
                                 o.task, probe->name()));
  if (o.width < 16 || o.height < 16 || o.width > 1920 || o.height > 1080)
    throw UsageError(fmt::format("--resolution {}x{}: must be between 16x16 and 1920x1080", o.width, o.height));
  fs::make_dirs(o.out);
  // Episode names continue an existing dataset.
  std::string first = episode::Dataset::next_episode_name(o.out);
  int base = std::stoi(first.substr(first.find('_') + 1));
  std::vector<EpisodeJob> jobs;
  for (int i = 0; i < o.episodes; ++i) jobs.push_back({i, o.seed + static_cast<uint64_t>(i), fmt::format("ep_{:06d}", base + i)});
  const int nproc = std::max(1, std::min(o.jobs, o.episodes));
  log::info("recording {} {} episode(s) (seeds {}..{}) into {} with {} process(es)", o.episodes, o.task, o.seed,
            o.seed + o.episodes - 1, o.out, nproc);

  Progress progress("collect " + o.task, o.episodes, "episodes");
  std::vector<Outcome> results;
  int ok = 0;
  auto account = [&](const Outcome& r) {
    results.push_back(r);
    ok += r.outcome == "success";
    progress.advance();
    progress.set_status(fmt::format("{} ok / {} done", ok, results.size()));
    if (r.outcome != "success") log::verbose("{}: {}", r.name, r.outcome);
  };

  if (nproc == 1) {
    for (const auto& j : jobs) account(record_one(o, j, true));
  } else {
    // One child process per worker, each with its own MuJoCo and EGL context.
    const int failed_workers = run_in_processes(
        nproc, jobs.size(), [&](size_t i) { return encode(record_one(o, jobs[i], false)); },
        [&](size_t, const std::string& line) { account(decode(line)); });
    if (failed_workers)
      throw Error(o.out, fmt::format("{} of {} worker processes failed; {} of {} episodes recorded", failed_workers,
                                     nproc, results.size(), o.episodes));
  }
  progress.finish();

  episode::Dataset::write_index(o.out);
  // Per-phase success over this run.
  auto names = probe->phases();
  std::vector<int> phase_ok(names.size(), 0);
  for (auto& r : results)
    for (size_t i = 0; i < r.phases.size() && i < names.size(); ++i) phase_ok[i] += r.phases[i];
  nlohmann::json summary = {{"task", o.task},       {"episodes", o.episodes}, {"seed", o.seed},
                            {"success", ok},        {"backend", o.backend},  {"operator", o.op},
                            {"resolution", {o.width, o.height}}, {"control_hz", o.control_hz}};
  std::string phase_line;
  for (size_t i = 0; i < names.size(); ++i) {
    summary["phases"][names[i]] = phase_ok[i];
    phase_line += fmt::format("{}{} {}/{}", phase_line.empty() ? "" : ", ", names[i], phase_ok[i], results.size());
  }
  write_provenance(o.out, {}, {{"collect", summary}});
  log::info("{}: {}/{} successful ({}); failed demos are kept with outcome 'failure'", o.out, ok, results.size(),
            phase_line);
  return kExitOk;
}

CommandSpec spec() {
  std::string tasks;
  for (auto& t : sim::task_names()) tasks += (tasks.empty() ? "" : ", ") + t;
  return {"collect",
          "Record demonstrations (sim: a scripted teleoperator; a real rig: VR controller + glove)",
          "Records episodes in the shared episode format into DIR (continuing its numbering):\n"
          "two global RGB-D cameras like D415s (optionally a wrist camera) with their true\n"
          "intrinsics and extrinsics, arm joints and TCP pose, hand joints (rad, ROHand order),\n"
          "commanded TCP and hand targets, the clutch button, and per-phase success detected\n"
          "automatically (annotations.json). Episode i uses seed S+i, so a run is reproducible.\n"
          "A failed demonstration is kept and marked 'failure'. Tasks: " +
              tasks +
              ".\nScripted success over seeds 0-149: pick_place 97%, open_jar 96%, open_oven 99%, pour 100%,\n"
              "toast_bread 99%.\n"
              "--task FILE.yaml records a task described in a task file (docs/TASKS.md).\n--jobs runs episodes in parallel processes; --video writes DIR/videos/<episode>.mp4\n"
              "(a PNG strip if no MP4 encoder is available).\n"
              "--rig rig.yaml with backend: real records teleoperated demonstrations on the rig's devices\n"
              "(lib/hw/teleop_session.h): the Quest controller (vr: webxr; a one-time pairing URL is printed, to\n"
              "open on the headset; squeeze\n"
              "pauses the arm, as the paper's clutch) moves the arm, the glove (its operator calibration from\n"
              "dq rig calibrate-glove) or hand tracking moves the hand; A starts an episode and ends it as a\n"
              "success, B as a failure; keys s / y / n / d (discard: outcome aborted, never deleted) / q.\n"
              "With spacemouse: {driver: spnav} in the rig instead of vr, a SpaceMouse (spacenavd) moves the arm\n"
              "in velocity mode (its left button pauses, the right one starts / ends as a success) and the glove\n"
              "the hand. A lost controller stream, a SpaceMouse unplugged or its daemon gone, an unplugged glove\n"
              "or a device fault stops the arm, keeps the frames and ends the session in one line.",
          {"dq collect --backend sim --task pick_place --operator scripted --episodes 50 --seed 0 --out data/pick",
           "dq collect --task pick_place --episodes 10 --resolution 320x240 --video --jobs 2 --out sample_data/pick_place",
           "dq collect --rig rig.yaml --task pick_place --who alice --out data/pick_real"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            auto res = std::make_shared<std::string>("640x480");
            app.add_option("--backend", o->backend, "Where to record: sim (the default)");
            app.add_option("--rig", o->rig,
                           "Rig description (rig.yaml) instead of --backend: its backend, calibration, control rate "
                           "and sim cameras are the defaults of --calib, --control-hz, --resolution, --wrist-camera");
            app.add_option("--task", o->task, "Task to demonstrate: a built-in task or a task file FILE.yaml (docs/TASKS.md)")->required();
            app.add_option("--operator", o->op,
                           "Who operates: scripted (a clean hand) or human (the same plans with a person's glove: "
                           "per-finger lag, noise and glitches, distinct grasp styles, a regrasp while carrying) or gesture "
                           "(the hand through five keyed gestures chosen at collection time: open, power, pinch, "
                           "hook, index_press — the paper's Q4 alternative to quantizing glove data afterwards)")
                ->capture_default_str();
            auto* episodes_opt = app.add_option("-n,--episodes", o->episodes, "Number of episodes (real rig: stop after this many; default until quit)")
                                     ->check(CLI::Range(1, 1000000))->capture_default_str();
            app.add_option("--seed", o->seed, "Seed of the first episode (episode i uses seed+i)")->capture_default_str();
            app.add_option("-o,--out", o->out, "Dataset directory (created if missing)")->required();
            app.add_option("-j,--jobs", o->jobs, "Episodes recorded in parallel processes")->check(CLI::Range(1, 256))->capture_default_str();
            app.add_flag("--video", o->video, "Also write an MP4 (or PNG strip) per episode under DIR/videos/");
            auto* res_opt = app.add_option("--resolution", *res, "Camera resolution WxH")->capture_default_str();
            auto* wrist_opt = app.add_flag("--wrist-camera", o->wrist, "Add the wrist camera (D435-like)");
            auto* calib_opt = app.add_option("--calib", o->calib,
                           "Calibration folder (dq calibrate solve): record its extrinsics for the fixed cameras "
                           "instead of the simulator's true ones, and cite it in meta.json");
            auto* hz_opt = app.add_option("--control-hz", o->control_hz, "Control/recording rate (10-20 Hz)")
                               ->check(CLI::Range(10.0, 20.0))->capture_default_str();
            app.add_option("--time-limit", o->time_limit, "Override the task's time limit (s); real rig: an episode's limit (300)");
            app.add_flag("--raycast", o->raycast, "Render with mj_ray instead of the EGL offscreen renderer");
            app.add_flag("--no-images", o->no_images, "Record low-dim data only (no cameras)");
            app.add_option("--png-level", o->png_level, "PNG compression level 0-9")->check(CLI::Range(0, 9))->capture_default_str();
            app.add_option("--who", o->who, "Real rig: the person teleoperating (recorded as the operator)")->capture_default_str();
            app.add_option("--session-seconds", o->session_seconds, "Real rig: end the session after this long (0: no limit)")
                ->capture_default_str();
            return [o, res, res_opt, wrist_opt, calib_opt, hz_opt, episodes_opt] {
              int w = 0, h = 0;
              char x = 0;
              if (std::sscanf(res->c_str(), "%d%c%d", &w, &x, &h) != 3 || (x != 'x' && x != 'X'))
                throw UsageError(fmt::format("--resolution '{}': expected WxH, e.g. 640x480", *res));
              o->width = w;
              o->height = h;
              if (!o->rig.empty()) {
                if (!o->backend.empty()) throw UsageError("give either --backend or --rig, not both");
                const hw::Rig rig = load_drivable_rig(o->rig, "dq collect", /*real_ok=*/true);
                o->backend = rig.backend;
                if (rig.backend == "real") {
                  if (calib_opt->count() == 0) o->calib = rig.calibration;
                  o->episodes_given = episodes_opt->count() > 0;
                  return run_collect_real(*o, rig);
                }
                if (res_opt->count() == 0) o->width = rig.sim.width, o->height = rig.sim.height;
                if (wrist_opt->count() == 0) o->wrist = rig.sim.wrist;
                if (hz_opt->count() == 0) o->control_hz = rig.control_hz;
                if (calib_opt->count() == 0) o->calib = rig.calibration;
              }
              return run_collect(*o);
            };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
