// The VR controller and the SpaceMouse behind one arm input (arm_input.h).
#include "hw/arm_input.h"

#include <optional>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::hw {

namespace {

// A 3x3 matrix as 9 numbers row by row (rig.yaml base_R's form), for the recording's provenance.
std::vector<double> row_major(const Eigen::Matrix3d& m) {
  std::vector<double> v(9);
  Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(v.data()) = m;
  return v;
}

class XrArmInput : public ArmInput {
 public:
  XrArmInput(XrServer& xr, const XrTeleopConfig& cfg) : xr_(xr), cfg_(cfg) {}
  void start(const Eigen::Vector3d& p, const Eigen::Matrix3d& R) override { tele_.emplace(cfg_, p, R); }
  void tick(double now, double dt) override {
    double at = 0;
    if (xr_.latest(&xf_, &at) && at != last_seen_) {
      tele_->on_frame(xf_, at);
      last_seen_ = at;
      have_ = true;
    }
    tele_->update(now, dt);
    if (tele_->state() == XrTeleop::State::kLost) throw Error("vr", "the controller stream was lost");
  }
  const Eigen::Vector3d& target_position() const override { return tele_->target_position(); }
  const Eigen::Matrix3d& target_rotation() const override { return tele_->target_rotation(); }
  bool following() const override { return tele_->state() == XrTeleop::State::kFollowing; }
  uint32_t buttons() const override {
    uint32_t b = 0;
    if (have_)
      for (size_t i = 0; i < xf_.pressed.size() && i < 32; ++i)
        if (xf_.pressed[i]) b |= 1u << i;
    return b;
  }
  int start_button() const override { return 4; }    // xr-standard A
  int failure_button() const override { return 5; }  // B
  const XrFrame* xr_frame() const override { return have_ ? &xf_ : nullptr; }
  std::string state() const override { return xr_state_name(tele_->state()); }
  std::string status() const override {
    const auto st = xr_.stats();
    const int64_t dropped = st.dropped_malformed + st.dropped_flood;
    return fmt::format("{} | vr {} frames{}", xr_.connected() ? "controller connected" : "no controller", st.frames,
                       dropped ? fmt::format(", {} dropped", dropped) : "");
  }
  nlohmann::json describe() const override {
    return {{"input", "webxr"},
            {"base_R", row_major(cfg_.base_R_xr)},
            {"scale", cfg_.scale},
            {"pause_button", cfg_.pause_button},
            {"max_speed", cfg_.max_speed},
            {"max_angular_speed", cfg_.max_angular_speed}};
  }
  std::string start_hint() const override { return "A"; }

 private:
  XrServer& xr_;
  XrTeleopConfig cfg_;
  std::optional<XrTeleop> tele_;
  XrFrame xf_;
  double last_seen_ = -1;
  bool have_ = false;
};

class SpaceMouseArmInput : public ArmInput {
 public:
  SpaceMouseArmInput(SpaceMouse& m, const SpaceMouseTeleopConfig& cfg) : m_(m), cfg_(cfg) {}
  void start(const Eigen::Vector3d& p, const Eigen::Matrix3d& R) override { tele_.emplace(cfg_, p, R); }
  void tick(double now, double dt) override {
    SpaceMouseEvent e;
    while (m_.poll(&e)) {  // throws when the daemon has gone
      tele_->on_event(e, now);
      ++events_;
    }
    tele_->update(now, dt);
    if (tele_->state() == SpaceMouseTeleop::State::kLost) throw Error("spacemouse", "the SpaceMouse was unplugged");
  }
  const Eigen::Vector3d& target_position() const override { return tele_->target_position(); }
  const Eigen::Matrix3d& target_rotation() const override { return tele_->target_rotation(); }
  // Clutch 1 while the arm may follow the puck (idle or moving), 0 while the pause button is held.
  bool following() const override { return tele_->state() != SpaceMouseTeleop::State::kPaused; }
  uint32_t buttons() const override { return tele_->buttons(); }
  int start_button() const override { return 1; }
  int failure_button() const override { return -1; }
  std::string state() const override { return spacemouse_state_name(tele_->state()); }
  std::string status() const override {
    return fmt::format("spacemouse{} {} events", m_.device_name().empty() ? "" : " (" + m_.device_name() + ")", events_);
  }
  nlohmann::json describe() const override {
    return {{"input", "spacemouse"},
            {"device", m_.device_name()},
            {"base_R", row_major(cfg_.base_R_dev)},
            {"full_scale", cfg_.full_scale},
            {"deadband", cfg_.deadband},
            {"pause_button", cfg_.pause_button},
            {"max_speed", cfg_.max_speed},
            {"max_angular_speed", cfg_.max_angular_speed}};
  }
  std::string start_hint() const override { return "the SpaceMouse's right button"; }

 private:
  SpaceMouse& m_;
  SpaceMouseTeleopConfig cfg_;
  std::optional<SpaceMouseTeleop> tele_;
  int64_t events_ = 0;
};

}  // namespace

std::unique_ptr<ArmInput> make_xr_arm_input(XrServer& xr, const XrTeleopConfig& cfg) {
  return std::make_unique<XrArmInput>(xr, cfg);
}
std::unique_ptr<ArmInput> make_spacemouse_arm_input(SpaceMouse& mouse, const SpaceMouseTeleopConfig& cfg) {
  return std::make_unique<SpaceMouseArmInput>(mouse, cfg);
}

}  // namespace dq::hw
