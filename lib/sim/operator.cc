#include "sim/operator.h"

#include <fmt/format.h>

#include <cmath>
#include <numbers>
#include <optional>

#include "core/error.h"
#include "core/log.h"
#include "sim/internal/operators.h"

namespace dq::sim {

namespace shapes {
// Glove-space shapes: thumb flexion, index, middle, ring, little, thumb rotation.
HandShape open(double thumb_rot) { return {0.08, 0.05, 0.05, 0.05, 0.05, thumb_rot}; }
HandShape power() { return {0.95, 0.95, 0.95, 0.95, 0.95, 0.93}; }
HandShape pinch() { return {0.95, 0.90, 0.85, 0.50, 0.40, 0.97}; }
HandShape hook() { return {0.10, 0.62, 0.62, 0.62, 0.62, 0.10}; }
HandShape index_press() { return {0.80, 0.02, 0.92, 0.92, 0.92, 0.65}; }
HandShape blend(const HandShape& a, const HandShape& b, double w) {
  HandShape r;
  for (int i = 0; i < kHandDof; ++i) r[i] = (1 - w) * a[i] + w * b[i];
  return r;
}
}  // namespace shapes

const std::vector<Gesture>& gestures() {
  static const std::vector<Gesture> g = {{"open", shapes::open(0.75)},
                                         {"power", shapes::power()},
                                         {"pinch", shapes::pinch()},
                                         {"hook", shapes::hook()},
                                         {"index_press", shapes::index_press()}};
  return g;
}

int nearest_gesture(const HandShape& shape) {
  int best = 0;
  double best_d = 1e300;
  for (size_t k = 0; k < gestures().size(); ++k) {
    double d = 0;
    for (int i = 0; i < kHandDof; ++i) d += (shape[i] - gestures()[k].shape[i]) * (shape[i] - gestures()[k].shape[i]);
    if (d < best_d) best_d = d, best = static_cast<int>(k);
  }
  return best;
}

namespace internal {

namespace {
double min_jerk(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * s * (10 - 15 * s + 6 * s * s);
}
}  // namespace

SegmentOperator::SegmentOperator(const Cell& cell, Rng rng, HandStyle style)
    : rng_(rng), dt_(1.0 / cell.options().control_hz), style_kind_(style) {
  // Where the person holds the controller in the tracking frame: somewhere in front of them.
  controller_.p = {rng_.uniform(-0.1, 0.1), rng_.uniform(0.15, 0.35), rng_.uniform(0.95, 1.15)};
  controller_.q = exp_rotation({rng_.normal(0, 0.1), rng_.normal(0, 0.1), rng_.normal(0, 0.3)});
  comfort_ = controller_;
  tremor_sigma_ = rng_.uniform(0.0006, 0.0018);
  glove_sigma_ = rng_.uniform(0.004, 0.012);
  hand_ = shapes::open(rng_.uniform(0.55, 0.8));
  if (style_kind_ == HandStyle::kHuman) {
    // Its own stream, seeded from a copy: the plan's stream (and so the arm's motion) is the
    // scripted operator's.
    Rng copy = rng_;
    hand_rng_ = Rng(copy.next_u64() ^ 0x68756d616e68616eULL, 0x68616e64);
    glove_sigma_ = hand_rng_.uniform(HumanHand::kSigmaLo, HumanHand::kSigmaHi);
    for (auto& t : finger_tau_) t = hand_rng_.uniform(HumanHand::kTauLo, HumanHand::kTauHi);
  }
}

int SegmentOperator::add(Segment s) {
  plan_.push_back(std::move(s));
  return static_cast<int>(plan_.size()) - 1;
}

TeleopInput SegmentOperator::act(const Cell& cell, const TeleopMapper& mapper) {
  TeleopInput in;
  // Start the next segment when the current one is over.
  while (!active_ || t_ >= cur_.duration) {
    // A person keeps moving until the robot is where they wanted it (up to a timeout).
    if (active_ && cur_.goal && cur_.clutch && t_ < cur_.duration + 2.5) {
      const Pose& c = cell.tcp_command();
      if ((c.p - goal_.p).norm() > 0.006 || rotation_error(c.q, goal_.q).norm() > 0.05) break;
    }
    if (next_ >= plan_.size()) {
      finished_ = true;
      break;
    }
    if (plan_[next_].end) {
      finished_ = true;
      break;
    }
    cur_ = plan_[next_++];
    if (cur_.retry_if && cur_.retry_from >= 0 && retries_left_ > 0 && cur_.retry_if(cell)) {
      --retries_left_;
      dq::log::verbose("operator: '{}' check failed, starting over at '{}'", cur_.name, plan_[cur_.retry_from].name);
      style_["retries"] = style_.value("retries", 0) + 1;
      next_ = static_cast<size_t>(cur_.retry_from);
      continue;
    }
    active_ = true;
    t_ = 0;
    start_ = cell.tcp_command();
    goal_ = cur_.goal ? cur_.goal(cell, start_) : start_;
    if (cur_.duration <= 0) {
      // Travel at the person's pace: distance over speed, with a floor for short moves.
      double rot = rotation_error(start_.q, goal_.q).norm();
      cur_.duration = std::max(0.8, std::max((goal_.p - start_.p).norm() / (cur_.speed > 0 ? cur_.speed : speed_), rot / 0.9));
    }
    hand_start_ = hand_;
    if (style_kind_ == HandStyle::kGesture && cur_.hand) {
      // A key press: the hand's command is the nearest gesture, at once.
      const int g = nearest_gesture(*cur_.hand);
      if (g != gesture_) {
        gesture_ = g;
        style_["gestures"].push_back(gestures()[g].name);
      }
    }
    ctrl_start_ = controller_;
    if (cur_.on_start) cur_.on_start(cell);
    dq::log::verbose("operator: segment {} ({:.2f} s) from [{:.3f} {:.3f} {:.3f}] to [{:.3f} {:.3f} {:.3f}]", cur_.name,
                     cur_.duration, start_.p.x(), start_.p.y(), start_.p.z(), goal_.p.x(), goal_.p.y(), goal_.p.z());
  }
  t_ += dt_;
  const double s = finished_ ? 1.0 : min_jerk(t_ / std::max(cur_.duration, 1e-6));
  // Hand: smooth, continuous motion toward the segment's shape.
  if (cur_.hand)
    for (int i = 0; i < kHandDof; ++i) hand_[i] = hand_start_[i] + s * ((*cur_.hand)[i] - hand_start_[i]);
  if (style_kind_ == HandStyle::kGesture) {
    // Keys, not a glove: the channels are the chosen gesture exactly (open until a key).
    if (gesture_ < 0) gesture_ = 0, style_["gestures"].push_back(gestures()[0].name);
    for (int i = 0; i < kHandDof; ++i) in.glove[i] = gestures()[gesture_].shape[i];
  } else if (style_kind_ == HandStyle::kHuman) {
    // Each finger lags the intended shape at its own pace; the glove adds correlated noise
    // and, now and then, a glitch (one channel off by a tenth or more for a few ticks).
    if (!finger_init_) finger_ = hand_, finger_init_ = true;
    for (int i = 0; i < kHandDof; ++i) {
      finger_[i] += (1 - std::exp(-dt_ / finger_tau_[i])) * (hand_[i] - finger_[i]);
      glove_noise_[i] = 0.7 * glove_noise_[i] + 0.3 * hand_rng_.normal(0, glove_sigma_) * 1.9;
      if (glitch_ticks_[i] > 0) {
        --glitch_ticks_[i];
      } else if (hand_rng_.uniform() < HumanHand::kGlitchPerTick) {
        glitch_ticks_[i] = 2 + static_cast<int>(hand_rng_.below(5));
        glitch_[i] = (hand_rng_.uniform() < 0.5 ? -1 : 1) * hand_rng_.uniform(0.1, 0.25);
      }
      const double g = glitch_ticks_[i] > 0 ? glitch_[i] : 0.0;
      in.glove[i] = std::clamp(finger_[i] + glove_noise_[i] + g, 0.0, 1.0);
    }
  } else {
    for (int i = 0; i < kHandDof; ++i) {
      glove_noise_[i] = 0.85 * glove_noise_[i] + 0.15 * rng_.normal(0, glove_sigma_) * 2.5;
      in.glove[i] = std::clamp(hand_[i] + glove_noise_[i], 0.0, 1.0);
    }
  }
  // Arm: the desired TCP pose along the segment, expressed as a controller pose through the
  // mapper's references (a person sees the robot and moves their hand accordingly).
  Pose desired;
  desired.p = start_.p + s * (goal_.p - start_.p);
  desired.q = start_.q.slerp(s, goal_.q);
  for (int i = 0; i < 3; ++i) tremor_[i] = 0.8 * tremor_[i] + 0.2 * rng_.normal(0, tremor_sigma_) * 3.0;
  if (!cur_.clutch || finished_) {
    // Paused: the arm holds; the person brings the controller back to a comfortable pose.
    in.clutch = false;
    controller_.p = ctrl_start_.p + s * (comfort_.p - ctrl_start_.p);
    controller_.q = ctrl_start_.q.slerp(s, comfort_.q);
  } else {
    in.clutch = true;
    if (mapper.engaged()) {
      const Pose& cr = mapper.controller_reference();
      const Pose& tr = mapper.tcp_reference();
      controller_.p = cr.p + (desired.p - tr.p) + tremor_;
      controller_.q = (desired.q * tr.q.conjugate() * cr.q).normalized();
    }
    // Not yet engaged: pressing the button now makes the current controller pose the
    // reference; the arm starts from where it is.
  }
  in.controller = controller_;
  return in;
}

Pose grasp_pose(const Eigen::Vector3d& p, double yaw, double pitch_down) {
  Pose g;
  g.p = p;
  g.q = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                           Eigen::AngleAxisd(std::numbers::pi / 2 + pitch_down, Eigen::Vector3d::UnitY()));
  return g;
}

double travel_time(Rng& rng, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double speed_lo, double speed_hi,
                   double min_s) {
  return std::max(min_s, (b - a).norm() / rng.uniform(speed_lo, speed_hi));
}

}  // namespace internal

HandStyle parse_hand_style(const std::string& name) {
  if (name == "scripted") return HandStyle::kScripted;
  if (name == "human") return HandStyle::kHuman;
  if (name == "gesture") return HandStyle::kGesture;
  throw UsageError(fmt::format("operator '{}': expected scripted, human or gesture", name));
}

const char* hand_style_name(HandStyle s) {
  switch (s) {
    case HandStyle::kHuman: return "human";
    case HandStyle::kGesture: return "gesture";
    default: return "scripted";
  }
}

std::unique_ptr<ScriptedOperator> make_scripted_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style) {
  const Task::Script sc = task.script();
  if (sc.name == "pick_place") return internal::make_pick_place_operator(task, cell, rng, style, sc.roles);
  if (sc.name == "toast_bread") return internal::make_toast_bread_operator(task, cell, rng, style, sc.roles);
  if (sc.name == "open_jar") return internal::make_open_jar_operator(task, cell, rng, style);
  if (sc.name == "open_oven") return internal::make_open_oven_operator(task, cell, rng, style);
  if (sc.name == "pour") return internal::make_pour_operator(task, cell, rng, style);
  if (sc.name.empty())
    throw dq::Error(fmt::format("task '{}' has no scripted operator (its task file names no operator: script)", task.name()));
  throw dq::Error(fmt::format("task '{}': no scripted operator '{}'", task.name(), sc.name));
}

}  // namespace dq::sim
