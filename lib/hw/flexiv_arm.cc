// The Flexiv Rizon arm through the Flexiv RDK 1.x (arm.h), compiled only when CMake finds
// flexiv_rdk 1.x (the vendor's SDK, not a Debian package). On connection: clear a fault if there
// is one, enable, wait until operational (E-stop released, enabling allowed), then the
// non-real-time Cartesian motion-force mode (NRT_CARTESIAN_MOTION_FORCE) with pure motion control
// — the mode RISE deploys with. move_to() sends the period's target pose [x y z qw qx qy qz]
// (SendCartesianMotionForce; the controller smooths between targets at the RDK's default speed
// limits); read() reports the TCP pose and joint positions, and throws once the arm is in fault.
#include <flexiv/rdk/robot.hpp>

#include <atomic>
#include <chrono>
#include <thread>

#include <fmt/format.h>

#include "core/error.h"
#include "hw/internal/flexiv_arm.h"

namespace dq::hw::internal {

namespace {

double steady_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

class FlexivArm : public Arm {
 public:
  FlexivArm(const DeviceSpec& spec, const std::string& rig_path) : serial_(spec.serial) {
    if (serial_.empty()) throw Error(rig_path, "arm: driver flexiv needs 'serial' (the robot's, e.g. Rizon4-062077)");
    try {
      robot_ = std::make_unique<flexiv::rdk::Robot>(serial_);
      if (robot_->fault() && !robot_->ClearFault())
        throw Error("arm", fmt::format("Flexiv {}: in fault, and the fault could not be cleared", serial_));
      robot_->Enable();
      const auto t0 = std::chrono::steady_clock::now();
      while (!robot_->operational()) {
        if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(30))
          throw Error("arm", fmt::format("Flexiv {}: not operational 30 s after enabling (E-stop released? enabling "
                                         "button?)",
                                         serial_));
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      robot_->SwitchMode(flexiv::rdk::Mode::NRT_CARTESIAN_MOTION_FORCE);
      const auto info = robot_->info();
      model_ = info.model_name.empty() ? "flexiv" : info.model_name;
      dof_ = static_cast<int>(info.DoF);
    } catch (const Error&) {
      throw;
    } catch (const std::exception& e) {
      throw Error("arm", fmt::format("Flexiv {}: {}", serial_, e.what()));
    }
  }
  ~FlexivArm() override {
    try {
      if (robot_) robot_->Stop();
    } catch (const std::exception&) {
    }
  }

  std::string driver() const override { return "flexiv"; }
  std::string model() const override { return model_; }
  int dof() const override { return dof_; }

  void read(ArmState& s) override {
    try {
      if (robot_->fault()) throw Error("arm", fmt::format("Flexiv {}: the robot reports a fault", serial_));
      const auto st = robot_->states();
      s.stamp = steady_s();
      std::copy(st.tcp_pose.begin(), st.tcp_pose.end(), s.tcp.begin());
      s.joints.resize(st.q.size());
      std::copy(st.q.begin(), st.q.end(), s.joints.begin());
    } catch (const Error&) {
      throw;
    } catch (const std::exception& e) {
      throw Error("arm", fmt::format("Flexiv {}: {}", serial_, e.what()));
    }
  }

  void move_to(const std::array<double, 7>& tcp) override {
    if (stopped_) return;
    try {
      robot_->SendCartesianMotionForce(tcp);
    } catch (const std::exception& e) {
      throw Error("arm", fmt::format("Flexiv {}: {}", serial_, e.what()));
    }
  }

  void stop() override {
    if (stopped_.exchange(true)) return;
    try {
      robot_->Stop();
    } catch (const std::exception&) {
    }
  }
  bool stopped() const override { return stopped_; }

 private:
  std::string serial_, model_;
  int dof_ = 7;
  std::unique_ptr<flexiv::rdk::Robot> robot_;
  std::atomic<bool> stopped_{false};
};

}  // namespace

std::unique_ptr<Arm> make_flexiv_arm(const DeviceSpec& spec, const std::string& rig_path) {
  return std::make_unique<FlexivArm>(spec, rig_path);
}

}  // namespace dq::hw::internal
