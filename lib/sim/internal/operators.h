// Scripted operators: a segment executor (minimum-jerk motion between goals computed when
// each segment starts, from what the operator sees) and one plan builder per task.
#pragma once
#include <map>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "sim/operator.h"

namespace dq::sim::internal {

struct Segment {
  std::string name;
  double duration = 1.0;  // s
  // Goal TCP pose, computed when the segment starts (start = the TCP command then).
  std::function<Pose(const Cell&, const Pose& start)> goal;
  std::optional<HandShape> hand;  // glove shape reached at the end of the segment
  bool clutch = true;             // false: a pause (arm holds, controller repositioned)
  std::function<void(const Cell&)> on_start;
  double speed = 0;  // m/s for duration <= 0 (0: the operator's pace)
  // A person who sees things went wrong starts over: when this segment is due and
  // retry_if holds, the plan continues at segment `retry_from` instead (a limited number of
  // times per demo).
  std::function<bool(const Cell&)> retry_if;
  int retry_from = -1;
  bool end = false;  // the plan ends here (segments after it are only reached by retries)
};

class SegmentOperator : public ScriptedOperator {
 public:
  SegmentOperator(const Cell& cell, Rng rng, HandStyle style = HandStyle::kScripted);
  // The human hand's own random stream (kHuman only; the plan's stream stays the scripted one).
  Rng& hand_rng() { return hand_rng_; }
  TeleopInput act(const Cell& cell, const TeleopMapper& mapper) override;
  bool finished() const override { return finished_; }
  nlohmann::json style() const override { return style_; }
  // Appends a segment; returns its index (for retry_from).
  int add(Segment s);
  void set_max_retries(int n) { retries_left_ = n; }
  void set_retry_target(int segment, int target) { plan_[segment].retry_from = target; }
  Rng& rng() { return rng_; }
  nlohmann::json& style_json() { return style_; }
  void set_speed(double v) { speed_ = v; }

 private:
  Rng rng_;
  double dt_;
  std::vector<Segment> plan_;
  size_t next_ = 0;
  int retries_left_ = 2;
  bool active_ = false, finished_ = false;
  Segment cur_;
  double t_ = 0;
  Pose start_, goal_, controller_, ctrl_start_, comfort_;
  HandShape hand_{}, hand_start_{};
  Eigen::Vector3d tremor_ = Eigen::Vector3d::Zero();
  std::array<double, kHandDof> glove_noise_{};
  double speed_ = 0.14;
  double tremor_sigma_ = 0.001, glove_sigma_ = 0.01;
  nlohmann::json style_ = nlohmann::json::object();
  // kHuman: per-finger lag (time constants), glove reading after the lag, glitches.
  HandStyle style_kind_ = HandStyle::kScripted;
  Rng hand_rng_;
  std::array<double, kHandDof> finger_tau_{}, finger_{}, glitch_{};
  std::array<int, kHandDof> glitch_ticks_{};
  bool finger_init_ = false;
  // kGesture: the gesture whose key was last pressed (-1: none yet).
  int gesture_ = -1;
};

// The human hand's parameters (drawn once per demo from the operator's hand stream).
struct HumanHand {
  static constexpr double kTauLo = 0.06, kTauHi = 0.35;       // s, per-finger lag
  static constexpr double kSigmaLo = 0.015, kSigmaHi = 0.035;  // glove noise (0..1 units)
  static constexpr double kGlitchPerTick = 0.004;              // per finger
};

// Segment goals relative to where the segment starts: straight up by dz (down for dz < 0), or
// straight to height z; the orientation kept.
inline std::function<Pose(const Cell&, const Pose&)> move_up(double dz) {
  return [dz](const Cell&, const Pose& s) {
    Pose g = s;
    g.p.z() += dz;
    return g;
  };
}
inline std::function<Pose(const Cell&, const Pose&)> to_height(double z) {
  return [z](const Cell&, const Pose& s) {
    Pose g = s;
    g.p.z() = z;
    return g;
  };
}

// TCP orientation for a top grasp: fingers forward along `yaw`, tilted `pitch_down` rad
// below horizontal, palm facing down.
Pose grasp_pose(const Eigen::Vector3d& p, double yaw, double pitch_down);
double travel_time(Rng& rng, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double speed_lo, double speed_hi,
                   double min_s);

// pick_place's roles: object (a free object, default "toy"), container (an open box, default "bin").
std::unique_ptr<ScriptedOperator> make_pick_place_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style,
                                                           const std::map<std::string, std::string>& roles = {});
// toast_bread's roles: slice (a free object), toaster (its slot at the toaster's origin), lever.
std::unique_ptr<ScriptedOperator> make_toast_bread_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style,
                                                            const std::map<std::string, std::string>& roles);
std::unique_ptr<ScriptedOperator> make_open_jar_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style);
std::unique_ptr<ScriptedOperator> make_open_oven_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style);
std::unique_ptr<ScriptedOperator> make_pour_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style);

}  // namespace dq::sim::internal
