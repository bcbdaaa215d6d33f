// The SpaceMouse through libspnav, and velocity-mode teleoperation from it (spacemouse.h).
#include "hw/spacemouse.h"

#include <spnav.h>
// spnav.h includes Xlib, whose `#define Success 0` breaks Eigen::ComputationInfo's Success in the
// Eigen headers below (clang refuses it: scripts/fuzz.sh rig); nothing here uses Xlib's.
#ifdef Success
#undef Success
#endif
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "core/error.h"

namespace dq::hw {

SpaceMouse::SpaceMouse(const std::string& socket) : socket_(socket) {
  if (!socket.empty()) ::setenv("SPNAV_SOCKET", socket.c_str(), 1);
  if (spnav_open() == -1)
    throw Error("spacemouse", socket.empty() ? std::string("cannot reach spacenavd (is it running? libspnav looks at "
                                                           "$SPNAV_SOCKET, /etc/spnavrc and /var/run/spnav.sock)")
                                             : fmt::format("cannot reach spacenavd at {} (is it running?)", socket));
  protocol_ = spnav_protocol();
  char buf[128] = {0};
  if (protocol_ >= 1 && spnav_dev_name(buf, sizeof buf) >= 0) name_ = buf;
}

SpaceMouse::~SpaceMouse() { spnav_close(); }

bool SpaceMouse::poll(SpaceMouseEvent* e) {
  // libspnav reads a closed connection as "no event": look first.
  char c;
  const ssize_t n = ::recv(spnav_fd(), &c, 1, MSG_PEEK | MSG_DONTWAIT);
  if (n == 0) throw Error("spacemouse", "spacenavd closed the connection (the daemon stopped)");
  if (n < 0) {
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return false;
    throw Error("spacemouse", fmt::format("reading from spacenavd: {}", std::strerror(errno)));
  }
  spnav_event ev;
  const int type = spnav_poll_event(&ev);
  if (type == 0) return false;
  *e = SpaceMouseEvent{};
  if (type == SPNAV_EVENT_MOTION) {
    e->kind = SpaceMouseEvent::Kind::kMotion;
    e->axes = {ev.motion.x, ev.motion.y, ev.motion.z, ev.motion.rx, ev.motion.ry, ev.motion.rz};
    e->period_ms = static_cast<int>(ev.motion.period);
  } else if (type == SPNAV_EVENT_BUTTON) {
    e->kind = SpaceMouseEvent::Kind::kButton;
    e->button = ev.button.bnum;
    e->press = ev.button.press != 0;
  } else if (type == SPNAV_EVENT_DEV && ev.dev.op == SPNAV_DEV_RM) {
    e->kind = SpaceMouseEvent::Kind::kDeviceRemoved;
  }
  return true;
}

SpaceMouseTeleop::SpaceMouseTeleop(const SpaceMouseTeleopConfig& cfg, const Eigen::Vector3d& p, const Eigen::Matrix3d& R)
    : cfg_(cfg) {
  if (!(cfg.full_scale > 0) || !(cfg.deadband >= 0 && cfg.deadband < 1) || !(cfg.max_speed > 0) ||
      !(cfg.max_angular_speed > 0) || !(cfg.idle_s > 0) || (cfg.box_max - cfg.box_min).minCoeff() <= 0)
    throw UsageError("spacemouse teleop: full scale, speeds and idle time must be > 0, the dead band in [0, 1), the box non-empty");
  reset(p, R);
}

void SpaceMouseTeleop::reset(const Eigen::Vector3d& p, const Eigen::Matrix3d& R) {
  p_ = p;
  R_ = R;
  axes_ = {};
  buttons_ = 0;
  last_motion_ = -1;
  lost_ = false;
  state_ = State::kIdle;
  v_.setZero();
  w_.setZero();
}

void SpaceMouseTeleop::on_event(const SpaceMouseEvent& e, double now) {
  switch (e.kind) {
    case SpaceMouseEvent::Kind::kMotion:
      axes_ = e.axes;
      last_motion_ = now;
      break;
    case SpaceMouseEvent::Kind::kButton:
      if (e.button >= 0 && e.button < 32) {
        if (e.press)
          buttons_ |= 1u << e.button;
        else
          buttons_ &= ~(1u << e.button);
      }
      break;
    case SpaceMouseEvent::Kind::kDeviceRemoved: lost_ = true; break;
    case SpaceMouseEvent::Kind::kOther: break;
  }
}

void SpaceMouseTeleop::update(double now, double dt) {
  clipped_ = false;
  v_.setZero();
  w_.setZero();
  if (lost_) {
    state_ = State::kLost;
    return;
  }
  if (cfg_.pause_button >= 0 && cfg_.pause_button < 32 && (buttons_ >> cfg_.pause_button & 1u)) {
    state_ = State::kPaused;  // motion ignored; on release the arm goes on from the held target
    return;
  }
  if (last_motion_ < 0 || now - last_motion_ > cfg_.idle_s) {
    state_ = State::kIdle;
    return;
  }
  // Device counts -> [-1, 1] with the dead band -> base-frame velocities.
  auto unit = [&](int v) {
    const double u = std::clamp(v / cfg_.full_scale, -1.0, 1.0);
    return std::abs(u) < cfg_.deadband ? 0.0 : u;
  };
  const Eigen::Vector3d lin(unit(axes_[0]), unit(axes_[1]), unit(axes_[2]));
  const Eigen::Vector3d ang(unit(axes_[3]), unit(axes_[4]), unit(axes_[5]));
  v_ = cfg_.max_speed * (cfg_.base_R_dev * lin);
  w_ = cfg_.max_angular_speed * (cfg_.base_R_dev * ang);
  state_ = v_.isZero() && w_.isZero() ? State::kIdle : State::kMoving;
  const double h = std::max(dt, 0.0);
  const Eigen::Vector3d want = p_ + v_ * h;
  p_ = want.cwiseMax(cfg_.box_min).cwiseMin(cfg_.box_max);
  clipped_ = (p_ - want).norm() > 0;
  if (w_.norm() > 0)  // a twist about a base-frame axis through the TCP
    R_ = Eigen::Quaterniond(Eigen::AngleAxisd(w_.norm() * h, w_.normalized()).toRotationMatrix() * R_)
             .normalized()
             .toRotationMatrix();
}

const char* spacemouse_state_name(SpaceMouseTeleop::State s) {
  switch (s) {
    case SpaceMouseTeleop::State::kIdle: return "idle";
    case SpaceMouseTeleop::State::kMoving: return "moving";
    case SpaceMouseTeleop::State::kPaused: return "paused";
    case SpaceMouseTeleop::State::kLost: return "lost";
  }
  return "?";
}

}  // namespace dq::hw
