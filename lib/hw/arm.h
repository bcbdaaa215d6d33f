// dq/hw: a robot arm as the real backend drives it — its measured TCP and joints, a Cartesian
// target per control period (the non-real-time Cartesian mode RISE uses on the Flexiv Rizon 4:
// the controller tracks the last pose sent), and a stop.
//
// Drivers: `emulated` — a first-order follower standing in for the arm in tests and for trying
// the rig without hardware; `flexiv` (rig.yaml `arm: {driver: flexiv, serial: Rizon4-062077}`) —
// the Flexiv arm through the vendor's RDK 1.x in its non-real-time Cartesian motion-force mode
// (internal/flexiv_arm.h), built only when CMake finds flexiv_rdk (not a Debian package), else
// refused in one line (make_arm).
//
// The emulated arm: the TCP follows the target with time constant `tau` (position and rotation,
// the rotation along the geodesic), at most `max_speed` m/s and `max_angular_speed` rad/s;
// targets are clamped to the workspace box (clamped() counts them); its motion is integrated in
// 1 ms steps on the steady clock whenever it is read or commanded, so it moves between calls as a
// real arm does, without a thread. stop() holds the current pose and ignores later targets until
// resume(). inject_fault() makes every later call throw, as a driver does when the robot reports
// a fault or the link drops. It has no joint kinematics (joints() is empty; Meta::arm_dof 0).
// With a log file (rig.yaml `arm: {driver: emulated, log: arm.jsonl}`) it appends one JSON line per
// command as it receives it — {"t": s, "move": [x y z qw qx qy qz]} (with "clamped": true when it
// fell outside the workspace box, "ignored": true after a stop), {"t": s, "refused": "..."},
// {"t": s, "stop": true}, {"t": s, "resume": true} — flushed per line, t on the steady clock
// (as xr_clock_s()): what a real arm would have been told, read by the fault-injection tests.
//
// Threading: one thread drives an Arm, except stop(), which any thread may call.
// Allocation: read() into a caller's state and move_to() allocate nothing.
#pragma once
#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hw/rig.h"

namespace dq::hw {

struct ArmState {
  double stamp = 0;                                 // seconds, the steady clock (as xr_clock_s())
  std::array<double, 7> tcp{0, 0, 0, 1, 0, 0, 0};  // base frame, x y z qw qx qy qz
  std::vector<double> joints;                      // rad (empty for the emulated arm)
};

class Arm {
 public:
  virtual ~Arm() = default;
  virtual std::string driver() const = 0;
  virtual std::string model() const = 0;  // Meta::robot
  virtual int dof() const = 0;            // joints reported (Meta::arm_dof)
  // Throws dq::Error("arm", ...) when the arm is in fault or does not answer.
  virtual void read(ArmState& s) = 0;
  // The Cartesian target the controller tracks until the next one (base frame, x y z qw qx qy qz).
  virtual void move_to(const std::array<double, 7>& tcp) = 0;
  virtual void stop() = 0;  // holds where it is; idempotent; any thread
  virtual bool stopped() const = 0;
};

struct EmulatedArmOptions {
  std::array<double, 7> start{0.5, 0.0, 0.3, 0, 1, 0, 0};  // TCP at power-on (pointing down)
  double tau = 0.08;                  // s, first-order time constant
  double max_speed = 0.5;             // m/s
  double max_angular_speed = 2.0;     // rad/s
  Eigen::Vector3d box_min{0.2, -0.5, 0.0}, box_max{0.9, 0.5, 0.7};  // workspace (base frame, m)
  std::string log;  // append every command here, one JSON line each (empty: none)
};

class EmulatedArm : public Arm {
 public:
  explicit EmulatedArm(const EmulatedArmOptions& opt = {});
  ~EmulatedArm() override;
  EmulatedArm(const EmulatedArm&) = delete;
  EmulatedArm& operator=(const EmulatedArm&) = delete;
  std::string driver() const override { return "emulated"; }
  std::string model() const override { return "emulated_arm"; }
  int dof() const override { return 0; }
  void read(ArmState& s) override;
  void move_to(const std::array<double, 7>& tcp) override;
  void stop() override;
  bool stopped() const override { return stopped_; }
  void resume();  // accept targets again (after stop())

  void inject_fault(const std::string& what);  // every later read()/move_to() throws `what`
  int64_t clamped() const { return clamped_; }
  int64_t targets() const { return targets_; }  // move_to() calls accepted
  std::array<double, 7> target() const;

 private:
  using clock = std::chrono::steady_clock;
  void integrate();  // up to now, in 1 ms steps (mu_ held)
  void check_fault() const;
  void log(const std::string& line);  // mu_ held
  EmulatedArmOptions opt_;
  std::FILE* log_ = nullptr;
  mutable std::mutex mu_;
  Eigen::Vector3d p_, target_p_;
  Eigen::Quaterniond q_, target_q_;
  clock::time_point last_;
  std::atomic<bool> stopped_{false};
  bool faulted_ = false;
  std::string fault_;
  int64_t clamped_ = 0, targets_ = 0;
};

// The arm a rig names (rig.yaml `arm:`). Throws dq::Error(rig.path, ...) for a driver this build
// lacks (flexiv: the RDK is not part of this build).
std::unique_ptr<Arm> make_arm(const DeviceSpec& spec, const std::string& rig_path);

}  // namespace dq::hw
