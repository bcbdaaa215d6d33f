// The simulated backend: the MuJoCo cell of lib/sim driven through the Backend interface.
#include <atomic>
#include <chrono>
#include <thread>
#include <mutex>

#include "core/error.h"
#include "hw/backend.h"

#ifdef DQ_HAVE_SIM
#include "sim/cell.h"
#include "sim/episode_runner.h"
#include "sim/task.h"
#endif

namespace dq::hw {

#ifdef DQ_HAVE_SIM
namespace {

class SimBackend : public Backend {
 public:
  explicit SimBackend(const SimBackendOptions& o) : opt_(o) {
    sim::CellOptions co;
    co.control_hz = o.control_hz;
    co.cameras = sim::default_cameras(o.width, o.height, false);
    co.allow_egl = o.allow_egl;
    sim::TaskCell tc = sim::make_task_cell(o.task, o.seed, co);
    task_ = std::move(tc.task);
    cell_ = std::move(tc.cell);
    tracker_ = std::make_unique<sim::PhaseTracker>(*task_);
    limit_ = o.time_limit > 0 ? o.time_limit : task_->time_limit();
    infos_ = cell_->camera_infos();
    pending_.reserve(64);
    period_ = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(1.0 / o.control_hz));
  }

  std::string name() const override { return "sim"; }

  episode::Meta describe() const override {
    episode::Meta m;
    m.task = task_->name();
    m.operator_name = "policy";
    m.source = "sim";
    m.arm_dof = sim::kArmDof;
    m.control_rate_hz = opt_.control_hz;
    m.cameras = infos_;
    m.notes = task_->description();
    m.extra = {{"sim", {{"seed", opt_.seed}, {"time_limit", limit_}}}, {"layout", task_->layout()}};
    return m;
  }

  void capture(std::vector<episode::CameraFrame>& frames, double* stamp) override {
    // Rendered straight into the caller's images (reused: no allocation after the first call).
    frames.resize(static_cast<size_t>(cell_->num_cameras()));
    for (int i = 0; i < cell_->num_cameras(); ++i) cell_->render_into(i, frames[i].color, frames[i].depth);
    if (stamp) *stamp = cell_->time();
    if (opt_.realtime && !paced_) {  // the first period starts at the first capture
      next_ = clock::now() + period_;
      paced_ = true;
    }
  }

  RobotState state() override {
    RobotState s;
    s.stamp = cell_->time();
    s.tcp = cell_->tcp().to_array();
    auto q = cell_->joints();
    s.joints.assign(q.begin(), q.end());
    s.hand = cell_->hand();
    return s;
  }

  void read_state(RobotState& s) override {
    s.stamp = cell_->time();
    s.tcp = cell_->tcp().to_array();
    auto q = cell_->joints();
    s.joints.resize(q.size());
    std::copy(q.begin(), q.end(), s.joints.begin());
    s.hand = cell_->hand();
  }

  void command(const std::vector<std::array<double, 7>>& path, const std::array<double, 6>& hand) override {
    if (stopped_) {
      hold();
      return;
    }
    if (path.empty()) return;
    // Sub-steps share the control period; the cell's controller rate-limits each of them.
    const int n = static_cast<int>(path.size());
    const int substeps = cell_->substeps();
    cell_->command_hand(hand);
    pending_.assign(path.begin(), path.end());
    per_target_ = std::max(1, substeps / n);
  }

  void advance() override {
    if (stopped_) hold();
    const int substeps = cell_->substeps();
    int done = 0;
    if (!stopped_ && !pending_.empty()) {
      for (size_t i = 0; i < pending_.size(); ++i) {
        cell_->command_tcp(sim::Pose::from_array(pending_[i]));
        int n = i + 1 == pending_.size() ? substeps - done : per_target_;
        cell_->step_physics(n);
        done += n;
      }
      pending_.clear();
    } else {
      cell_->step_physics(substeps);
    }
    tracker_->update(*cell_, frame_++);
    if (opt_.realtime) {
      auto now = clock::now();
      if (!paced_) {
        next_ = now + period_;
        paced_ = true;
      } else if (now < next_) {
        std::this_thread::sleep_until(next_);
        next_ += period_;
      } else {
        next_ = now + period_;  // overrun: start the next period now
      }
    }
  }

  void safe_stop() override { stopped_ = true; }
  bool stopped() const override { return stopped_; }

  std::vector<episode::Phase> phases() const override {
    std::vector<episode::Phase> out;
    for (size_t i = 0; i < tracker_->names().size(); ++i)
      out.push_back({tracker_->names()[i], tracker_->frames()[i] >= 0, tracker_->frames()[i]});
    return out;
  }
  bool task_over() const override { return tracker_->all_reached() || cell_->time() >= limit_; }

 private:
  void hold() {
    if (!held_) {
      cell_->command_tcp(cell_->tcp());
      held_ = true;
    }
  }
  SimBackendOptions opt_;
  std::unique_ptr<sim::Task> task_;
  std::unique_ptr<sim::Cell> cell_;
  std::unique_ptr<sim::PhaseTracker> tracker_;
  std::vector<episode::CameraInfo> infos_;
  std::vector<std::array<double, 7>> pending_;
  int per_target_ = 1;
  int64_t frame_ = 0;
  double limit_ = 0;
  std::atomic<bool> stopped_{false};
  bool held_ = false;
  using clock = std::chrono::steady_clock;
  clock::duration period_{};
  clock::time_point next_{};
  bool paced_ = false;
};

}  // namespace

std::unique_ptr<Backend> make_sim_backend(const SimBackendOptions& opt) { return std::make_unique<SimBackend>(opt); }
#else
std::unique_ptr<Backend> make_sim_backend(const SimBackendOptions&) {
  throw Error("this dq was built without the simulator (lib/sim)");
}
#endif

}  // namespace dq::hw
