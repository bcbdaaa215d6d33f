// The emulated arm (a first-order follower) and the arm a rig names.
#include "hw/arm.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "core/error.h"
#if DQ_HAVE_FLEXIV_RDK
#include "hw/internal/flexiv_arm.h"
#endif

namespace dq::hw {

namespace {
Eigen::Quaterniond quat_of(const std::array<double, 7>& a) {
  Eigen::Quaterniond q(a[3], a[4], a[5], a[6]);
  const double n = q.norm();
  if (!(n > 1e-9)) return Eigen::Quaterniond::Identity();
  q.coeffs() /= n;
  return q;
}
}  // namespace

EmulatedArm::EmulatedArm(const EmulatedArmOptions& opt) : opt_(opt) {
  if (!(opt.tau > 0) || !(opt.max_speed > 0) || !(opt.max_angular_speed > 0))
    throw Error("emulated arm", "tau, max_speed and max_angular_speed must be positive");
  p_ = Eigen::Vector3d(opt.start[0], opt.start[1], opt.start[2]).cwiseMax(opt.box_min).cwiseMin(opt.box_max);
  q_ = quat_of(opt.start);
  target_p_ = p_;
  target_q_ = q_;
  last_ = clock::now();
  if (!opt.log.empty()) {
    log_ = std::fopen(opt.log.c_str(), "a");
    if (!log_) throw Error(opt.log, fmt::format("the emulated arm cannot open its log: {}", std::strerror(errno)));
  }
}

EmulatedArm::~EmulatedArm() {
  if (log_) std::fclose(log_);
}

void EmulatedArm::log(const std::string& line) {
  if (!log_) return;
  const double t = std::chrono::duration<double>(clock::now().time_since_epoch()).count();
  std::fprintf(log_, "{\"t\": %.6f, %s}\n", t, line.c_str());
  std::fflush(log_);
}

void EmulatedArm::check_fault() const {
  if (faulted_) throw Error("arm", fault_);
}

void EmulatedArm::integrate() {
  const auto now = clock::now();
  double remaining = std::chrono::duration<double>(now - last_).count();
  last_ = now;
  // Long gaps (a paused process) are integrated too, but capped: the arm has converged by then.
  remaining = std::min(remaining, 20 * opt_.tau + 1.0);
  const double h = 1e-3;
  while (remaining > 0) {
    const double dt = std::min(h, remaining);
    remaining -= dt;
    // Position: v = (target - p) / tau, at most max_speed.
    Eigen::Vector3d v = (target_p_ - p_) / opt_.tau;
    const double speed = v.norm();
    if (speed > opt_.max_speed) v *= opt_.max_speed / speed;
    p_ += v * dt;
    // Rotation: along the geodesic to the target, rate angle / tau, at most max_angular_speed.
    Eigen::AngleAxisd err(target_q_ * q_.conjugate());
    double angle = err.angle();
    Eigen::Vector3d axis = err.axis();
    if (angle > M_PI) angle -= 2 * M_PI;  // the short way
    if (std::abs(angle) > 1e-12) {
      double w = angle / opt_.tau;
      w = std::clamp(w, -opt_.max_angular_speed, opt_.max_angular_speed);
      q_ = Eigen::Quaterniond(Eigen::AngleAxisd(w * dt, axis)) * q_;
      q_.normalize();
    }
  }
}

void EmulatedArm::read(ArmState& s) {
  std::lock_guard<std::mutex> l(mu_);
  check_fault();
  integrate();
  s.stamp = std::chrono::duration<double>(last_.time_since_epoch()).count();
  s.tcp = {p_.x(), p_.y(), p_.z(), q_.w(), q_.x(), q_.y(), q_.z()};
  s.joints.clear();
}

void EmulatedArm::move_to(const std::array<double, 7>& tcp) {
  std::lock_guard<std::mutex> l(mu_);
  check_fault();
  integrate();
  const bool finite = std::all_of(tcp.begin(), tcp.end(), [](double v) { return std::isfinite(v); });
  if (log_ && finite) {
    const Eigen::Vector3d p(tcp[0], tcp[1], tcp[2]);
    const bool out = p != p.cwiseMax(opt_.box_min).cwiseMin(opt_.box_max);
    log(fmt::format("\"move\": [{:.9g}]{}{}", fmt::join(tcp, ", "), out ? ", \"clamped\": true" : "",
                    stopped_ ? ", \"ignored\": true" : ""));
  }
  if (stopped_) return;
  if (!finite) {
    log("\"refused\": \"non-finite\"");
    throw Error("arm", "a non-finite TCP target was refused");
  }
  Eigen::Vector3d p(tcp[0], tcp[1], tcp[2]);
  const Eigen::Vector3d c = p.cwiseMax(opt_.box_min).cwiseMin(opt_.box_max);
  if (c != p) ++clamped_;
  target_p_ = c;
  target_q_ = quat_of(tcp);
  ++targets_;
}

void EmulatedArm::stop() {
  std::lock_guard<std::mutex> l(mu_);
  if (!faulted_) integrate();
  target_p_ = p_;
  target_q_ = q_;
  stopped_ = true;
  log("\"stop\": true");
}

void EmulatedArm::resume() {
  std::lock_guard<std::mutex> l(mu_);
  stopped_ = false;
  log("\"resume\": true");
}

void EmulatedArm::inject_fault(const std::string& what) {
  std::lock_guard<std::mutex> l(mu_);
  faulted_ = true;
  fault_ = what;
}

std::array<double, 7> EmulatedArm::target() const {
  std::lock_guard<std::mutex> l(mu_);
  return {target_p_.x(), target_p_.y(), target_p_.z(), target_q_.w(), target_q_.x(), target_q_.y(), target_q_.z()};
}

std::unique_ptr<Arm> make_arm(const DeviceSpec& spec, const std::string& rig_path) {
  if (spec.driver == "emulated") {
    EmulatedArmOptions o;
    o.log = spec.log;
    return std::make_unique<EmulatedArm>(o);
  }
  if (spec.driver == "flexiv") {
#if DQ_HAVE_FLEXIV_RDK
    return internal::make_flexiv_arm(spec, rig_path);
#else
    throw Error(rig_path, "arm: driver 'flexiv' needs the Flexiv RDK, which this build does not include "
                          "(install flexiv_rdk 1.x and rebuild; use driver: emulated to try the rig without the arm)");
#endif
  }
  throw Error(rig_path, fmt::format("arm: driver '{}' unknown (emulated, flexiv)", spec.driver));
}

}  // namespace dq::hw
