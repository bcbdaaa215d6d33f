#include "hw/xr_teleop.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace dq::hw {

namespace {
[[noreturn]] void bad(const std::string& why) { throw Error("xr message", why); }

// A finite number of at most `bound` in magnitude (NaN-safe: a NaN fails `<=`).
double number(const nlohmann::json& v, const char* what, double bound = 1e6) {
  if (!v.is_number()) bad(fmt::format("{} is not a number", what));
  const double d = v.get<double>();
  if (!std::isfinite(d)) bad(fmt::format("{} is not finite", what));
  if (!(std::abs(d) <= bound)) bad(fmt::format("{} {:.4g} is out of range (at most {:g} in magnitude)", what, d, bound));
  return d;
}
}  // namespace

XrFrame parse_xr_message(const std::string& text, size_t max_bytes) {
  if (text.size() > max_bytes) bad(fmt::format("{} bytes, more than the {} allowed", text.size(), max_bytes));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception&) {
    bad("not JSON");
  }
  if (!j.is_object()) bad("not a JSON object");
  if (!j.contains("v") || !j["v"].is_number_integer() || j["v"].get<int>() != 1) bad("schema version 'v' is not 1");
  XrFrame f;
  f.t = j.contains("t") ? number(j["t"], "t", 1e10) : 0.0;
  if (!j.contains("pose") || !j["pose"].is_array() || j["pose"].size() != 7) bad("'pose' must be [x, y, z, qx, qy, qz, qw]");
  double v[7];
  for (int i = 0; i < 7; ++i) v[i] = number(j["pose"][i], "a pose value", i < 3 ? kXrMaxPosition : 2.0);
  f.p = {v[0], v[1], v[2]};
  f.q = Eigen::Quaterniond(v[6], v[3], v[4], v[5]);
  if (!(std::abs(f.q.norm() - 1.0) <= 1e-3)) bad(fmt::format("the pose quaternion has norm {:.4f}, not 1", f.q.norm()));
  f.q.normalize();
  if (j.contains("buttons")) {
    if (!j["buttons"].is_array() || j["buttons"].size() > 32) bad("'buttons' must be a list of at most 32");
    for (const auto& b : j["buttons"]) {
      if (!b.is_object() || !b.contains("pressed") || !b["pressed"].is_boolean()) bad("a button needs 'pressed' (true/false)");
      f.pressed.push_back(b["pressed"].get<bool>());
      f.values.push_back(b.contains("value") ? number(b["value"], "a button value") : 0.0);
    }
  }
  if (j.contains("axes")) {
    if (!j["axes"].is_array() || j["axes"].size() > 16) bad("'axes' must be a list of at most 16");
    for (const auto& a : j["axes"]) f.axes.push_back(number(a, "an axis"));
  }
  if (j.contains("hand")) {
    const auto& h = j["hand"];
    if (!h.is_object() || !h.contains("joints") || !h["joints"].is_array() || h["joints"].size() != kXrHandJoints)
      bad(fmt::format("'hand' must be {{\"handedness\": \"right\" | \"left\", \"joints\": [{} x [x, y, z]]}}", kXrHandJoints));
    const std::string side = h.contains("handedness") && h["handedness"].is_string() ? h["handedness"].get<std::string>() : "";
    if (side != "right" && side != "left") bad("'hand.handedness' must be \"right\" or \"left\"");
    XrHand hand;
    hand.right = side == "right";
    for (int i = 0; i < kXrHandJoints; ++i) {
      const auto& p = h["joints"][i];
      if (!p.is_array() || p.size() != 3) bad("a hand joint must be [x, y, z]");
      hand.joints[i] = {number(p[0], "a hand joint", kXrMaxPosition), number(p[1], "a hand joint", kXrMaxPosition),
                        number(p[2], "a hand joint", kXrMaxPosition)};
    }
    f.hand = hand;
  }
  return f;
}

XrTeleop::XrTeleop(const XrTeleopConfig& cfg, const Eigen::Vector3d& p, const Eigen::Matrix3d& R) : cfg_(cfg) {
  if (!(cfg.scale > 0) || !(cfg.max_speed > 0) || !(cfg.max_angular_speed > 0) || !(cfg.stale_s > 0) ||
      !(cfg.lost_s > cfg.stale_s) || !((cfg.box_max - cfg.box_min).minCoeff() > 0) || !cfg.base_R_xr.allFinite())
    throw UsageError("xr teleop: scale, speeds and timeouts must be > 0, lost_s > stale_s, and the box non-empty");
  reset(p, R);
}

void XrTeleop::reset(const Eigen::Vector3d& p, const Eigen::Matrix3d& R) {
  p_ = ref_p_ = p;
  R_ = ref_R_ = R;
  state_ = State::kWaiting;
  last_.reset();
  need_ref_ = true;
}

void XrTeleop::on_frame(const XrFrame& f, double now) {
  if (state_ == State::kLost) return;  // until reset()
  last_ = f;
  last_time_ = now;
}

void XrTeleop::rereference() {
  ctl_ref_p_ = cfg_.base_R_xr * last_->p;
  ctl_ref_R_ = cfg_.base_R_xr * last_->q.toRotationMatrix() * cfg_.base_R_xr.transpose();
  ref_p_ = p_;
  ref_R_ = R_;
  need_ref_ = false;
}

void XrTeleop::update(double now, double dt) {
  clipped_ = false;
  if (state_ == State::kLost) return;
  if (!last_) {
    state_ = State::kWaiting;
    return;
  }
  const double age = now - last_time_;
  if (age > cfg_.lost_s) {
    state_ = State::kLost;
    return;
  }
  if (age > cfg_.stale_s) {  // hold; re-reference when frames return
    state_ = State::kStale;
    need_ref_ = true;
    return;
  }
  if (last_->button(cfg_.pause_button)) {
    state_ = State::kPaused;
    need_ref_ = true;  // on release: the controller's pose then is the new reference
    return;
  }
  if (need_ref_) rereference();
  state_ = State::kFollowing;
  // The desired pose: the arm's reference moved by the controller's scaled displacement.
  const Eigen::Vector3d c = cfg_.base_R_xr * last_->p;
  const Eigen::Matrix3d Rc = cfg_.base_R_xr * last_->q.toRotationMatrix() * cfg_.base_R_xr.transpose();
  Eigen::Vector3d want_p = ref_p_ + cfg_.scale * (c - ctl_ref_p_);
  const Eigen::Matrix3d want_R = Rc * ctl_ref_R_.transpose() * ref_R_;
  // A frame whose pose overflows on the way (the parser bounds it; a caller's frame may not be):
  // the target holds, and the next good frame re-references. The box and the rate limit below
  // would not stop a NaN.
  if (!want_p.allFinite() || !want_R.allFinite()) {
    ++rejected_;
    need_ref_ = true;
    state_ = State::kStale;
    return;
  }
  // Workspace, then the rate limits from the last target (NaN-safe comparisons).
  const Eigen::Vector3d clamped = want_p.cwiseMax(cfg_.box_min).cwiseMin(cfg_.box_max);
  clipped_ = clamped != want_p;
  want_p = clamped;
  const double max_step = cfg_.max_speed * std::max(dt, 0.0);
  Eigen::Vector3d step = want_p - p_;
  if (!(step.norm() <= max_step)) step *= max_step / step.norm();
  p_ += step;
  const Eigen::Quaterniond q0(R_), q1(want_R);
  const double ang = q0.angularDistance(q1), max_ang = cfg_.max_angular_speed * std::max(dt, 0.0);
  R_ = (!(ang <= max_ang) ? q0.slerp(max_ang / ang, q1) : q1).normalized().toRotationMatrix();
}

const char* xr_state_name(XrTeleop::State s) {
  switch (s) {
    case XrTeleop::State::kWaiting: return "waiting";
    case XrTeleop::State::kFollowing: return "following";
    case XrTeleop::State::kPaused: return "paused";
    case XrTeleop::State::kStale: return "stale";
    case XrTeleop::State::kLost: return "lost";
  }
  return "?";
}

}  // namespace dq::hw
