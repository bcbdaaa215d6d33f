// The trials of an evaluation protocol (trial_runner.h).
#include "deploy/trial_runner.h"

#include <algorithm>
#include <filesystem>
#include <memory>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "data_formats/episode.h"
#include "deploy/control_loop.h"
#include "deploy/policy_runner.h"
#include "deploy/rollout_record.h"
#include "hw/backend.h"

namespace dq::deploy {

namespace stdfs = std::filesystem;
using nlohmann::json;

namespace {

// The backend as the control loop sees it, with two taps: every captured frame goes to the
// trial's video and every state read (one per tick, after the capture) adds the measured TCP
// to the executed path. Everything else is forwarded.
class TapBackend : public hw::Backend {
 public:
  TapBackend(hw::Backend& inner, exports::VideoSink* video, int max_steps) : in_(inner), video_(video) {
    tcp_.reserve(static_cast<size_t>(std::max(0, max_steps)) + 1);
  }
  std::string name() const override { return in_.name(); }
  episode::Meta describe() const override { return in_.describe(); }
  void capture(std::vector<episode::CameraFrame>& frames, double* stamp) override {
    in_.capture(frames, stamp);
    if (video_) video_->add(frames);
  }
  bool image_stamps(std::array<double, episode::kMaxCameras>* s) const override { return in_.image_stamps(s); }
  bool capture_nearest(double stamp, std::vector<episode::CameraFrame>& frames) override {
    if (!in_.capture_nearest(stamp, frames)) return false;
    if (video_) video_->add(frames);
    return true;
  }
  bool images_received(std::array<int64_t, episode::kMaxCameras>* n) const override { return in_.images_received(n); }
  bool image_age_limits(std::array<double, episode::kMaxCameras>* l) const override { return in_.image_age_limits(l); }
  hw::RobotState state() override { return in_.state(); }
  void read_state(hw::RobotState& s) override {
    in_.read_state(s);
    tcp_.push_back({s.tcp[0], s.tcp[1]});
  }
  void command(const std::vector<std::array<double, 7>>& path, const std::array<double, 6>& hand) override {
    in_.command(path, hand);
  }
  void advance() override { in_.advance(); }
  void safe_stop() override { in_.safe_stop(); }
  bool stopped() const override { return in_.stopped(); }
  std::vector<episode::Phase> phases() const override { return in_.phases(); }
  bool task_over() const override { return in_.task_over(); }
  const PathXY& tcp_xy() const { return tcp_; }

 private:
  hw::Backend& in_;
  exports::VideoSink* video_;
  PathXY tcp_;
};

}  // namespace

std::string relative_to_eval(const std::string& out, const stdfs::path& path) {
  return stdfs::absolute(path).lexically_normal().lexically_relative(stdfs::absolute(out).lexically_normal()).generic_string();
}

std::vector<TrialPlan> plan_trials(const Protocol& p, const std::string& protocol_path, int width, int height,
                                   int inference_steps, bool video) {
  std::vector<TrialPlan> plans;
  for (const auto& pol : p.policies) {
    TrialPlan plan;
    PolicyRunner runner(pol.ckpt);
    if (!runner.predicts_hand_joints())
      throw Error(pol.ckpt, fmt::format("policy '{}' predicts a 1-D gripper action (trained on a gripper dataset); the sim "
                                        "backend's hand has 6 joints", pol.name));
    plan.res = camera_resolution(runner.trained_cameras(), width, height);
    if (inference_steps >= 0) {
      plan.inference_steps = inference_steps;
      try {
        runner.set_inference_steps(plan.inference_steps);
      } catch (const UsageError& e) {
        throw UsageError(fmt::format("--inference-steps: policy '{}': {}", pol.name, e.what()));
      }
    } else if (pol.inference_steps) {
      plan.inference_steps = *pol.inference_steps;
      try {
        runner.set_inference_steps(plan.inference_steps);
      } catch (const UsageError& e) {
        throw Error(protocol_path, fmt::format("policy '{}': inference_steps: {}", pol.name, e.what()));
      }
    }
    plan.steps_used = runner.inference_steps();
    // Options a trial would refuse, refused here once (not by every worker process).
    if (pol.replan_every) {
      if (*pol.replan_every < 1 || *pol.replan_every > runner.horizon())
        throw Error(protocol_path, fmt::format("policy '{}': replan_every must be 1..{} (its horizon)", pol.name, runner.horizon()));
    }
    if (runner.scheme() == policy::HandScheme::kCode || runner.scheme() == policy::HandScheme::kClassify)
      plan.num_codes = runner.normalization().num_codes;
    if (video) {
      plan.demos = load_demonstrations(pol.ckpt);
      if (plan.demos.tcp_xy.empty()) log::info("policy '{}': plots without the demonstrations ({})", pol.name, plan.demos.note);
    }
    log::verbose("policy '{}': cameras {}x{}{}, {} DDIM steps", pol.name, plan.res.width, plan.res.height,
                 plan.res.trained ? " (training resolution)" : "", runner.inference_steps());
    plans.push_back(std::move(plan));
  }
  return plans;
}

TrialResult run_trial(const TrialSetup& o, const Protocol& p, const PolicyEntry& pol, const TrialPlan& plan, int trial,
                      bool warn_cameras) {
  PolicyRunner runner(pol.ckpt);
  runner.set_inference_steps(plan.inference_steps);  // checked by the parent
  // Inference: sync by default (deterministic trials; the simulated clock pauses during
  // inference); a policy entry may ask for {inference: async}, which paces the cell in real
  // time (and makes the outcome depend on the machine's speed and load, e.g. --jobs). A real rig
  // always runs in real time.
  LoopConfig lc;
  if (pol.inference) lc.inference = parse_inference_mode(*pol.inference);
  bool realtime = lc.inference == InferenceMode::kAsync;
  if (pol.realtime) realtime = *pol.realtime;
  std::unique_ptr<hw::Backend> backend;
  if (o.real_rig) {
    hw::RealBackendOptions ro;
    ro.rig = *o.real_rig;
    ro.base_T_cam = o.base_T_cam;
    ro.calibration = o.calibration;
    backend = hw::make_real_backend(ro);
    realtime = true;
  } else {
    hw::SimBackendOptions so;
    so.task = p.task;
    so.seed = p.seeds[trial];
    so.width = plan.res.width;
    so.height = plan.res.height;
    so.allow_egl = !o.no_egl;
    so.base_T_cam = o.base_T_cam;
    so.calibration = o.calibration;
    so.realtime = realtime;
    backend = hw::make_sim_backend(so);
  }
  const episode::Meta live = backend->describe();
  const auto cam_diff = camera_differences(runner.trained_cameras(), live.cameras);
  if (warn_cameras && !cam_diff.empty()) log::warn("policy '{}': {}", pol.name, camera_warning(cam_diff, pol.ckpt));
  lc.max_steps = p.max_steps;
  lc.enabled = o.arm_enabled;
  lc.safety = o.safety;
  lc.seed = p.seeds[trial];
  // Unset options take the run's recommended settings (its training config's deploy: section).
  const std::string ensemble = pol.ensemble.value_or(runner.deploy_defaults().ensemble);
  lc.ensemble = parse_ensemble_mode(ensemble);
  lc.replan_every = pol.replan_every.value_or(runner.deploy_defaults().replan_every);

  std::unique_ptr<exports::VideoSink> video;
  const stdfs::path base = stdfs::path(o.out) / "videos" / pol.name / fmt::format("trial_{:03d}", trial);
  if (o.video) {
    fs::make_dirs(base.parent_path());
    video = std::make_unique<exports::VideoSink>(base, live.control_rate_hz, o.video_codec);
  }
  std::unique_ptr<episode::Writer> rec;
  stdfs::path ep_dir;
  if (!o.record.empty()) {
    // One dataset per policy; trial k is episode ep_<k>, so a resumed protocol (or parallel
    // workers) never collide. A half-written episode of an interrupted trial is replaced.
    const stdfs::path ds = stdfs::path(o.record) / pol.name;
    fs::make_dirs(ds);
    ep_dir = ds / fmt::format("ep_{:06d}", trial);
    if (stdfs::exists(ep_dir)) stdfs::remove_all(ep_dir);
    episode::Meta m = live;
    m.extra["policy"] = {{"name", pol.name},
                         {"ckpt", pol.ckpt},
                         {"hand", policy::hand_scheme_name(runner.scheme())},
                         {"ensemble", ensemble},
                         {"replan_every", lc.replan_every},
                         {"inference", to_string(lc.inference)},
                         {"realtime", realtime},
                         {"inference_steps", runner.inference_steps()}};
    if (o.real_rig) m.task = p.task;
    m.extra["eval"] = {{"protocol", o.protocol_path}, {"trial", trial}, {"seed", p.seeds[trial]}};
    rec = std::make_unique<episode::Writer>(ep_dir, m);
  }
  TapBackend tap(*backend, video.get(), lc.max_steps);
  auto rep = run_loop(tap, runner, lc, rec.get());
  TrialResult r;
  r.policy = pol.name;
  r.trial = trial;
  r.seed = p.seeds[trial];
  r.steps = rep.steps;
  for (const auto& name : p.phases) {
    bool ok = false, known = false;
    if (o.real_rig) {  // on the rig, the operator judges each phase
      ok = o.operator_scores(fmt::format("trial {} ({}): phase '{}' reached?", trial, pol.name, name));
      known = true;
    }
    for (const auto& ph : rep.phases)
      if (ph.name == name) {
        ok = ph.success;
        known = true;
      }
    if (!known) throw Error(o.protocol_path, "task '" + p.task + "' has no phase '" + name + "'");
    r.phases.push_back({name, ok});
  }
  r.extra = rep.to_json();
  if (o.real_rig) r.extra["scored_by"] = "operator";
  r.extra["realtime"] = realtime;
  r.extra["inference_steps"] = runner.inference_steps();
  r.extra["ensemble"] = ensemble;
  r.extra["replan_every"] = lc.replan_every;
  r.extra["cameras"] = {{"resolution", {plan.res.width, plan.res.height}}, {"training_resolution", plan.res.trained},
                        {"differences", cam_diff}};
  if (rec) {
    close_rollout(*rec, rep, "dq eval", fmt::format("dq eval {}: policy {} trial {} (seed {})", o.protocol_path, pol.name, trial, p.seeds[trial]));
    r.extra["episode"] = ep_dir.string();
  }
  if (video) {
    const stdfs::path v = video->finish();
    if (!v.empty()) r.extra["video"] = relative_to_eval(o.out, v);
    TrialPlot tp;
    std::string outcome;
    for (const auto& [name, ok] : r.phases) outcome += fmt::format("{}{} {}", outcome.empty() ? "" : ", ", name, ok ? "ok" : "failed");
    tp.title = fmt::format("{} trial {} (seed {}): {}; {} ticks, stopped: {}", pol.name, trial, p.seeds[trial], outcome, rep.steps,
                           rep.stop_reason());
    tp.executed = tap.tcp_xy();
    const auto end = backend->state().tcp;  // where the last tick left it
    tp.executed.push_back({end[0], end[1]});
    tp.demos = plan.demos.tcp_xy;
    tp.demos_note = plan.demos.note;
    if (live.extra.contains("layout")) tp.layout = live.extra["layout"];
    tp.codes = rep.codes;
    tp.num_codes = plan.num_codes;
    tp.phases = rep.phases;
    const stdfs::path plot = base.string() + "_plot.png";
    save_trial_plot(plot, tp);
    r.extra["plot"] = relative_to_eval(o.out, plot);
  }
  return r;
}

}  // namespace dq::deploy
