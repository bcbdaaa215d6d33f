#include "sim/episode_runner.h"

#include <fmt/format.h>

#include "core/error.h"

namespace dq::sim {

TaskCell make_task_cell(const std::string& task, uint64_t seed, const CellOptions& options) {
  TaskCell tc;
  tc.task = make_task(task);
  Rng layout_rng(seed, 1);
  SceneSpec scene = tc.task->build(layout_rng);
  tc.cell = std::make_unique<Cell>(scene, options);
  tc.task->bind(*tc.cell);
  std::array<double, kHandDof> hand0{};
  hand0[5] = glove_to_rad(5, 0.6);
  tc.cell->reset(arm_home(), hand0, 0.4);
  return tc;
}

EpisodeRunner::EpisodeRunner(const EpisodeConfig& cfg) : cfg_(cfg) {
  CellOptions o;
  o.timestep = cfg_.timestep;
  o.control_hz = cfg_.control_hz;
  o.cameras = cfg_.cameras.empty() ? default_cameras(cfg_.width, cfg_.height, cfg_.wrist_camera) : cfg_.cameras;
  o.allow_egl = cfg_.allow_egl;
  TaskCell tc = make_task_cell(cfg_.task, cfg_.seed, o);
  task_ = std::move(tc.task);
  cell_ = std::move(tc.cell);
  // The operator's stream is independent of the layout's: (seed, 2).
  Rng op_rng(cfg_.seed, 2);
  op_ = make_scripted_operator(*task_, *cell_, op_rng, cfg_.hand);
}

EpisodeRunner::~EpisodeRunner() = default;

episode::Meta EpisodeRunner::meta() const {
  episode::Meta m;
  m.task = task_->name();
  m.operator_name = hand_style_name(cfg_.hand);
  m.source = "sim";
  m.arm_dof = kArmDof;
  m.control_rate_hz = cfg_.control_hz;
  if (cfg_.render) m.cameras = cell_->camera_infos();
  m.notes = task_->description();
  nlohmann::json joints = nlohmann::json::array();
  for (auto* n : kArmJointNames) joints.push_back(n);
  nlohmann::json hr = nlohmann::json::array();
  for (auto& r : hand_joint_ranges()) hr.push_back({r.lo, r.hi});
  m.extra = {{"sim",
              {{"engine", fmt::format("mujoco {}", mj_versionString())},
               {"seed", cfg_.seed},
               {"physics_timestep", cfg_.timestep},
               {"substeps_per_control", cell_->substeps()},
               {"render_backend", cfg_.render ? (cfg_.allow_egl ? "egl (falls back to mj_ray)" : "mj_ray") : "none"},
               {"time_limit", cfg_.time_limit > 0 ? cfg_.time_limit : task_->time_limit()}}},
             {"layout", task_->layout()},
             {"operator_style", op_->style()},
             {"arm_joint_names", joints},
             {"hand_joint_ranges_rad", hr},
             {"buttons", {{"bit0", "clutch button held"}}}};
  if (cfg_.wrist_camera && cfg_.render)
    m.extra["wrist_camera_note"] = "base_T_cam of the wrist camera is its pose at frame 0; it moves with the hand";
  return m;
}

EpisodeResult EpisodeRunner::run(const FrameSink& sink) {
  PhaseTracker tracker(*task_);
  const double limit = cfg_.time_limit > 0 ? cfg_.time_limit : task_->time_limit();
  EpisodeResult res;
  int64_t k = 0;
  double done_since = -1;
  for (;; ++k) {
    Cell& c = *cell_;
    TeleopInput in = op_->act(c, mapper_);
    if (cfg_.rewrite_input) cfg_.rewrite_input(in, tracker.reached());
    Pose target = mapper_.arm_target(in, c.tcp_command());
    auto hand_target = mapper_.hand_target(in);
    // Record the measured state at this tick with the commands issued at it.
    episode::Frame f;
    f.seq = k;  // (the episode writer numbers frames itself; this is for other sinks)
    f.t = c.time();
    f.tcp = c.tcp().to_array();
    auto q = c.joints();
    f.joints.assign(q.begin(), q.end());
    f.hand = c.hand();
    std::vector<episode::CameraFrame> images;
    if (cfg_.render)
      for (auto& im : c.render()) images.push_back({im.color, im.depth});
    c.command_tcp(target);
    c.command_hand(hand_target);
    f.action_tcp = c.tcp_command().to_array();
    f.action_hand = c.hand_command();
    f.clutch = in.clutch ? 1 : 0;
    f.buttons = in.clutch ? 1u : 0u;
    if (sink) sink(f, images);
    c.step();
    tracker.update(c, k);
    if (tracker.all_reached() && op_->finished()) {
      if (done_since < 0) done_since = c.time();
      if (c.time() - done_since >= 0.3) {
        res.reason = "all phases reached";
        break;
      }
    }
    if (op_->finished() && !tracker.all_reached()) {
      if (done_since < 0) done_since = c.time();
      if (c.time() - done_since >= 1.5) {
        res.reason = fmt::format("operator finished but phase '{}' was not reached",
                                 tracker.names()[tracker.reached()]);
        break;
      }
    }
    if (c.time() >= limit) {
      res.reason = tracker.all_reached() ? "all phases reached (time limit)"
                                         : fmt::format("time limit {:.0f} s reached in phase '{}'", limit,
                                                       tracker.names()[tracker.reached()]);
      break;
    }
  }
  res.frames = k + 1;
  res.sim_time = cell_->time();
  res.success = tracker.all_reached();
  res.outcome = res.success ? "success" : "failure";
  for (size_t i = 0; i < tracker.names().size(); ++i)
    res.phases.push_back({tracker.names()[i], tracker.frames()[i] >= 0, tracker.frames()[i]});
  return res;
}

episode::Annotations EpisodeRunner::annotations(const EpisodeResult& r) const {
  episode::Annotations a;
  a.outcome = r.outcome;
  a.phases = r.phases;
  a.notes = r.reason;
  a.extra = {{"detector", "automatic (dq::sim task phase conditions)"},
             {"sim_time", r.sim_time},
             {"final_state", task_->state(*cell_)},
             {"operator", op_->style()}};
  return a;
}

}  // namespace dq::sim
