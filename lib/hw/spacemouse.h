// dq/hw: arm teleoperation from a 3Dconnexion SpaceMouse — the 6-DoF puck many labs own — through
// libspnav and the spacenavd daemon (Debian: spacenavd, libspnav-dev). A second arm input beside
// the VR controller (xr_teleop.h), with the same clutch: while the pause button is held the arm
// holds, and on release it continues from where it held, without a jump.
//
// SpaceMouse is the daemon connection: libspnav's AF_UNIX protocol (v1 when the daemon has it),
// at the socket `socket` if given (it sets $SPNAV_SOCKET, which libspnav heeds), else libspnav's
// own search ($SPNAV_SOCKET, `socket = ...` in /etc/spnavrc, /var/run/spnav.sock). libspnav keeps
// one connection per process, so only one SpaceMouse may be open at a time.
//
// SpaceMouseTeleop is velocity mode: the puck's deflection is a velocity, integrated each tick
// into the TCP target. libspnav's axes (a left-handed frame: x right, y up, z away from the user;
// rx, ry, rz the twists about them) go to the robot base by `base_R_dev` (default, the operator
// facing the robot's +x: device z -> base +x, x -> base -y, y -> base +z; the rotations likewise,
// as ROS's and YARP's SpaceMouse drivers map them). Each axis is divided by `full_scale` (the
// device's count at full deflection, about 350 on a SpaceNavigator), values under `deadband` of it
// are zero, and full deflection is max_speed (m/s) or max_angular_speed (rad/s); the target is
// clamped to the workspace box. A puck held still sends no events: a deflection with no event for
// `idle_s` is taken as released (velocity zero — ROS's zero_when_static). The daemon going away or
// the device being unplugged (a v1 device-removed event) is kLost: the caller stops the arm.
#pragma once
#include <array>
#include <cstdint>
#include <string>

#include <Eigen/Core>

namespace dq::hw {

struct SpaceMouseEvent {
  enum class Kind { kMotion, kButton, kDeviceRemoved, kOther } kind = Kind::kOther;
  std::array<int, 6> axes{};  // x, y, z, rx, ry, rz (device counts)
  int period_ms = 0;          // since the previous motion event (the daemon's)
  int button = 0;
  bool press = false;
};

class SpaceMouse {
 public:
  explicit SpaceMouse(const std::string& socket = "");  // throws dq::Error("spacemouse", reason)
  ~SpaceMouse();
  SpaceMouse(const SpaceMouse&) = delete;
  SpaceMouse& operator=(const SpaceMouse&) = delete;

  // The next pending event, without blocking; false when none. Throws dq::Error("spacemouse", ...)
  // when the daemon has closed the connection.
  bool poll(SpaceMouseEvent* e);
  const std::string& device_name() const { return name_; }  // from the daemon (protocol v1), else ""
  int protocol() const { return protocol_; }
  const std::string& socket() const { return socket_; }

 private:
  std::string socket_, name_;
  int protocol_ = 0;
};

struct SpaceMouseTeleopConfig {
  Eigen::Matrix3d base_R_dev = (Eigen::Matrix3d() << 0, 0, 1, -1, 0, 0, 0, 1, 0).finished();
  double full_scale = 350;          // device counts at full deflection
  double deadband = 0.05;           // fraction of full_scale
  double max_speed = 0.15;          // m/s at full deflection
  double max_angular_speed = 0.8;   // rad/s at full deflection
  int pause_button = 0;             // the left button
  double idle_s = 0.2;              // a deflection with no event for this long is taken as released
  Eigen::Vector3d box_min{0.25, -0.45, 0.02}, box_max{0.85, 0.45, 0.60};  // base frame, metres
};

class SpaceMouseTeleop {
 public:
  enum class State { kIdle, kMoving, kPaused, kLost };

  // `p`, `R`: the arm's TCP when teleoperation starts (the first target).
  SpaceMouseTeleop(const SpaceMouseTeleopConfig& cfg, const Eigen::Vector3d& p, const Eigen::Matrix3d& R);

  void on_event(const SpaceMouseEvent& e, double now);
  void update(double now, double dt);

  State state() const { return state_; }
  const Eigen::Vector3d& target_position() const { return p_; }
  const Eigen::Matrix3d& target_rotation() const { return R_; }
  bool clipped() const { return clipped_; }
  uint32_t buttons() const { return buttons_; }  // bit i: button i held
  // The base-frame linear (m/s) and angular (rad/s) velocity the last update applied.
  const Eigen::Vector3d& velocity() const { return v_; }
  const Eigen::Vector3d& angular_velocity() const { return w_; }
  void reset(const Eigen::Vector3d& p, const Eigen::Matrix3d& R);  // after kLost

 private:
  SpaceMouseTeleopConfig cfg_;
  State state_ = State::kIdle;
  Eigen::Vector3d p_, v_ = Eigen::Vector3d::Zero(), w_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_;
  std::array<int, 6> axes_{};
  double last_motion_ = -1;
  uint32_t buttons_ = 0;
  bool lost_ = false, clipped_ = false;
};

const char* spacemouse_state_name(SpaceMouseTeleop::State s);

}  // namespace dq::hw
