// The simulated backend: the MuJoCo cell of lib/sim driven through the Backend interface.
//
// The cameras are rendered on their own thread, as a real RGB-D camera's frames come from its
// driver's thread: at the end of advance() (and at the first capture) the physics state is
// copied (mj_copyData into a preallocated mjData) and handed to the camera thread, which
// renders it while advance() waits for the period boundary (pacing); capture() waits for that
// frame and copies it into the caller's images. The images show exactly the state a render at
// capture time would (nothing moves between advance() and the next capture()), so sync runs
// stay deterministic. Why a thread: the OpenGL driver (Mesa) allocates inside every render, and
// the control thread must not; the camera thread's allocations are the driver's.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <thread>
#include <mutex>

#include <fmt/format.h>

#include "core/error.h"
#include "hw/backend.h"

#include "sim/cell.h"
#include "sim/episode_runner.h"
#include "sim/task.h"

namespace dq::hw {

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
    if (!o.base_T_cam.empty())  // a calibration's extrinsics replace the true ones
      for (auto& ci : infos_) {
        auto it = o.base_T_cam.find(ci.name);
        if (it == o.base_T_cam.end())
          throw Error(o.calibration.is_object() ? o.calibration.value("dir", "calibration") : "calibration",
                      fmt::format("no extrinsics for the cell's camera '{}'", ci.name));
        ci.base_T_cam = it->second;
      }
    pending_.reserve(64);
    render_data_ = mj_makeData(cell_->model());
    cam_frames_.resize(static_cast<size_t>(cell_->num_cameras()));
    for (int i = 0; i < cell_->num_cameras(); ++i) {
      cam_frames_[i].color.create(infos_[i].height, infos_[i].width, CV_8UC3);
      cam_frames_[i].depth.create(infos_[i].height, infos_[i].width, CV_16UC1);
    }
    camera_ = std::thread([this] { camera_loop(); });
    period_ = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(1.0 / o.control_hz));
  }

  ~SimBackend() override {
    {
      std::lock_guard<std::mutex> l(cam_mu_);
      cam_quit_ = true;
    }
    cam_cv_.notify_all();
    camera_.join();
    mj_deleteData(render_data_);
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
    if (!opt_.calibration.is_null()) m.extra["calibration"] = opt_.calibration;
    return m;
  }

  void capture(std::vector<episode::CameraFrame>& frames, double* stamp) override {
    // The camera thread's frame of the current state, copied into the caller's images
    // (reused: no allocation once they have the cameras' sizes).
    if (!requested_) request_render();
    std::unique_lock<std::mutex> l(cam_mu_);
    cam_cv_.wait(l, [this] { return cam_state_ == kReady || cam_state_ == kFailed; });
    if (cam_state_ == kFailed) {
      cam_state_ = kIdle;
      requested_ = false;
      std::rethrow_exception(cam_error_);
    }
    const auto& src = cam_frames_;
    frames.resize(src.size());
    for (size_t i = 0; i < src.size(); ++i) {
      src[i].color.copyTo(frames[i].color);
      src[i].depth.copyTo(frames[i].depth);
    }
    cam_state_ = kIdle;
    requested_ = false;
    l.unlock();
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
        // The joint setpoints ramp to each target as in collection (Cell::step); a jump to the
        // target at the period's start moved the arm differently from the demonstrations.
        cell_->step_ramp(n);
        done += n;
      }
      pending_.clear();
    } else {
      cell_->step_physics(substeps);
    }
    tracker_->update(*cell_, frame_++);
    request_render();  // the next capture's frame, rendered during the pacing sleep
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
  // Copies the physics state for the camera thread and wakes it (waits if it is still
  // rendering the previous request, which only happens if capture() was skipped).
  void request_render() {
    std::unique_lock<std::mutex> l(cam_mu_);
    cam_cv_.wait(l, [this] { return cam_state_ != kRequested && cam_state_ != kRendering; });
    mj_copyData(render_data_, cell_->model(), cell_->data());
    cam_state_ = kRequested;
    requested_ = true;
    l.unlock();
    cam_cv_.notify_all();
  }
  void camera_loop() {
    std::unique_lock<std::mutex> l(cam_mu_);
    for (;;) {
      cam_cv_.wait(l, [this] { return cam_quit_ || cam_state_ == kRequested; });
      if (cam_quit_) break;
      cam_state_ = kRendering;
      l.unlock();
      std::exception_ptr err;
      try {
        for (int i = 0; i < cell_->num_cameras(); ++i)
          cell_->render_into(i, cam_frames_[i].color, cam_frames_[i].depth, render_data_);
      } catch (...) {
        err = std::current_exception();
      }
      l.lock();
      cam_error_ = err;
      cam_state_ = err ? kFailed : kReady;
      cam_cv_.notify_all();
    }
    l.unlock();
    cell_->release_renderer();  // the GL context belongs to this thread
  }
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
  // Camera thread (see the top of the file).
  enum CamState { kIdle, kRequested, kRendering, kReady, kFailed };
  mjData* render_data_ = nullptr;
  std::vector<episode::CameraFrame> cam_frames_;  // written by the camera thread
  std::mutex cam_mu_;
  std::condition_variable cam_cv_;
  CamState cam_state_ = kIdle;
  bool cam_quit_ = false, requested_ = false;
  std::exception_ptr cam_error_;
  std::thread camera_;  // last: started once everything above exists
};

}  // namespace

std::unique_ptr<Backend> make_sim_backend(const SimBackendOptions& opt) { return std::make_unique<SimBackend>(opt); }

}  // namespace dq::hw
