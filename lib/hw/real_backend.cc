// The real backend: the rig's arm, hand and cameras (arm.h, rohand.h, camera.h) composed behind
// the Backend interface, paced to the wall clock at the rig's control rate.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <thread>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "core/error.h"
#include "hw/arm.h"
#include "hw/backend.h"
#include "hw/camera.h"
#include "hw/rohand.h"

namespace dq::hw {

namespace {

class RealBackend : public Backend {
 public:
  explicit RealBackend(const RealBackendOptions& o) : opt_(o), rig_(o.rig) {
    const std::string& where = rig_.path;
    if (rig_.backend != "real") throw Error(where, "the real backend needs a rig with backend: real");
    if (!rig_.arm || !rig_.hand || rig_.cameras.empty())
      throw Error(where, "the real backend needs an arm, a hand and at least one camera");
    arm_ = make_arm(*rig_.arm, where);
    if (rig_.hand->driver != "rohand") throw Error(where, fmt::format("hand: driver '{}' unknown (rohand)", rig_.hand->driver));
    RoHandOptions ro;
    ro.node_id = rig_.hand->node;
    ro.baud = rig_.hand->baud;
    hand_ = std::make_unique<RoHand>(rig_.hand->port, ro);
    for (const auto& c : rig_.cameras) {
      cameras_.push_back(make_camera(c, where));
      episode::CameraInfo ci = cameras_.back()->info();
      ci.name = c.name;
      if (!o.base_T_cam.empty()) {  // a calibration's extrinsics replace the device's own
        auto it = o.base_T_cam.find(c.name);
        if (it == o.base_T_cam.end())
          throw Error(o.calibration.is_object() ? o.calibration.value("dir", "calibration") : "calibration",
                      fmt::format("no extrinsics for the rig's camera '{}'", c.name));
        ci.base_T_cam = it->second;
      }
      infos_.push_back(ci);
      const double period = cameras_.back()->frame_period_s() > 0 ? cameras_.back()->frame_period_s() : 1.0 / c.fps;
      age_limits_[cameras_.size() - 1] = c.max_image_age > 0 ? c.max_image_age : 3 * period;
    }
    box_ = workspace_of(rig_);
    period_ = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(1.0 / rig_.control_hz));
    pending_.reserve(64);
  }

  std::string name() const override { return "real"; }

  episode::Meta describe() const override {
    episode::Meta m;
    m.operator_name = "policy";
    m.source = "real";
    m.robot = arm_->model();
    m.arm_dof = arm_->dof();
    m.hand = "rohand";
    m.control_rate_hz = rig_.control_hz;
    m.cameras = infos_;
    nlohmann::json devices = {{"arm", {{"driver", rig_.arm->driver}, {"serial", rig_.arm->serial}}},
                              {"hand", {{"driver", rig_.hand->driver}, {"port", rig_.hand->port},
                                        {"protocol", hand_->protocol_version()}}}};
    for (size_t i = 0; i < rig_.cameras.size(); ++i)
      devices["cameras"].push_back({{"name", rig_.cameras[i].name}, {"driver", cameras_[i]->driver()},
                                    {"serial", rig_.cameras[i].serial}, {"source", rig_.cameras[i].source}});
    m.extra = {{"rig", {{"file", rig_.path}, {"devices", devices}}}};
    if (!opt_.calibration.is_null()) m.extra["calibration"] = opt_.calibration;
    return m;
  }

  // The newest frame of every camera.
  void capture(std::vector<episode::CameraFrame>& frames, double* stamp) override {
    frames.resize(cameras_.size());
    for (size_t i = 0; i < cameras_.size(); ++i) received_[i] = cameras_[i]->grab(frames[i], &image_stamps_[i]) + 1;
    // The capture time is the host's (the steady clock, as the arm's state stamps), not the
    // newest camera frame's: a camera that has no new frame by this tick (one at the control
    // rate, under load) hands the same frame again, and its stamp would repeat. The cameras' own
    // stamps are image_stamps() (recorded per frame as the images' age at the state read).
    if (stamp) *stamp = std::chrono::duration<double>(clock::now().time_since_epoch()).count();
    start_pacing();
  }

  bool capture_nearest(double stamp, std::vector<episode::CameraFrame>& frames) override {
    frames.resize(cameras_.size());
    for (size_t i = 0; i < cameras_.size(); ++i)
      received_[i] = cameras_[i]->grab_nearest(stamp, frames[i], &image_stamps_[i]) + 1;
    start_pacing();
    return true;
  }

  bool image_stamps(std::array<double, episode::kMaxCameras>* stamps) const override {
    *stamps = image_stamps_;
    return true;
  }

  bool images_received(std::array<int64_t, episode::kMaxCameras>* counts) const override {
    *counts = received_;
    return true;
  }

  bool image_age_limits(std::array<double, episode::kMaxCameras>* limits) const override {
    *limits = age_limits_;
    return true;
  }

  RobotState state() override {
    RobotState s;
    read_state(s);
    return s;
  }

  void read_state(RobotState& s) override {
    arm_->read(arm_state_);
    s.stamp = arm_state_.stamp;
    s.tcp = arm_state_.tcp;
    s.joints.resize(arm_state_.joints.size());
    std::copy(arm_state_.joints.begin(), arm_state_.joints.end(), s.joints.begin());
    s.hand = hand_->read().angle_rad;
  }

  void command(const std::vector<std::array<double, 7>>& path, const std::array<double, 6>& hand) override {
    if (stopped_ || path.empty()) return;
    for (size_t i = 0; i < path.size(); ++i) check_pose(path[i], i, path.size());
    for (int j = 0; j < episode::kHandDof; ++j)
      if (!std::isfinite(hand[j]))
        refuse("hand", fmt::format("a non-finite target for joint {} ({}) was refused: [{:.4g}]", j,
                                   episode::kHandJointNames[j], fmt::join(hand, ", ")));
    pending_.assign(path.begin(), path.end());
    for (auto& p : pending_) {  // sent with a unit quaternion
      const double n = std::sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6]);
      for (int k = 3; k < 7; ++k) p[k] /= n;
    }
    hand_->set_targets(hand);  // sends only when the targets change (rohand.h)
  }

  // Streams the period's sub-targets at equal fractions of the period (the first now), then
  // waits for the period's end. An overrun period is not made up.
  void advance() override {
    start_pacing();
    const auto start = next_ - period_;
    const size_t n = pending_.size();
    for (size_t i = 0; i < n && !stopped_; ++i) {
      std::this_thread::sleep_until(start + period_ * static_cast<int64_t>(i) / static_cast<int64_t>(n));
      arm_->move_to(pending_[i]);
    }
    pending_.clear();
    const auto now = clock::now();
    if (now < next_) {
      std::this_thread::sleep_until(next_);
      next_ += period_;
    } else {
      next_ = now + period_;
    }
  }

  void safe_stop() override {
    stopped_ = true;
    arm_->stop();
  }
  bool stopped() const override { return stopped_; }

 private:
  using clock = std::chrono::steady_clock;
  // Stops the arm and throws: nothing of the command reaches a driver.
  [[noreturn]] void refuse(const char* device, const std::string& why) {
    pending_.clear();
    safe_stop();
    throw Error(device, why + "; the arm was stopped");
  }
  // NaN-safe: every comparison is written so that a NaN fails it.
  void check_pose(const std::array<double, 7>& p, size_t i, size_t n) {
    const auto values = [&] { return fmt::format("[{:.6g}]", fmt::join(p, ", ")); };
    for (double v : p)
      if (!std::isfinite(v)) refuse("arm", fmt::format("a non-finite TCP target (sub-step {} of {}) was refused: {}", i + 1, n, values()));
    const double qn = std::sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6]);
    if (!(std::abs(qn - 1) <= 1e-3))
      refuse("arm", fmt::format("a TCP target whose quaternion has norm {:.6g}, not 1, was refused: {}", qn, values()));
    constexpr double kTol = 1e-9;
    for (int k = 0; k < 3; ++k)
      if (!(p[k] >= box_.lo[k] - kTol && p[k] <= box_.hi[k] + kTol))
        refuse("arm", fmt::format("a TCP target outside the workspace [{:.3f}, {:.3f}, {:.3f}] .. [{:.3f}, {:.3f}, {:.3f}] "
                                  "m was refused ({} {:.6g}): {}",
                                  box_.lo[0], box_.lo[1], box_.lo[2], box_.hi[0], box_.hi[1], box_.hi[2], "xyz"[k], p[k],
                                  values()));
  }
  // The first period starts at the first capture (or advance).
  void start_pacing() {
    if (paced_) return;
    next_ = clock::now() + period_;
    paced_ = true;
  }
  RealBackendOptions opt_;
  Rig rig_;
  std::unique_ptr<Arm> arm_;
  std::unique_ptr<RoHand> hand_;
  std::vector<std::unique_ptr<Camera>> cameras_;
  std::array<double, episode::kMaxCameras> image_stamps_{};
  std::array<int64_t, episode::kMaxCameras> received_{};
  std::array<double, episode::kMaxCameras> age_limits_{};
  Workspace box_;
  std::vector<episode::CameraInfo> infos_;
  ArmState arm_state_;
  std::vector<std::array<double, 7>> pending_;
  std::atomic<bool> stopped_{false};
  clock::duration period_{};
  clock::time_point next_{};
  bool paced_ = false;
};

}  // namespace

std::unique_ptr<Backend> make_real_backend(const RealBackendOptions& opt) { return std::make_unique<RealBackend>(opt); }

}  // namespace dq::hw
