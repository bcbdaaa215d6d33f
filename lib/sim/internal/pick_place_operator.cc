// Scripted pick_place demonstrations: reach over the toy with the palm down, descend,
// close the hand somewhere between a pinch and a power grasp, lift, carry over the bin
// (sometimes pausing the arm with the clutch on the way), lower, release, retreat.
#include <cmath>
#include <numbers>

#include "sim/internal/operators.h"

namespace dq::sim::internal {

std::unique_ptr<ScriptedOperator> make_pick_place_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style,
                                                           const std::map<std::string, std::string>& roles) {
  auto op = std::make_unique<SegmentOperator>(cell, rng.split(), style);
  const bool human = style == HandStyle::kHuman;
  Rng& r = op->rng();
  const auto layout = task.layout();
  const std::string object = roles.count("object") ? roles.at("object") : "toy";
  const std::string container = roles.count("container") ? roles.at("container") : "bin";
  const int toy = cell.body(object);
  const int bin = cell.body(container);
  const bool is_box = layout[object]["shape"] == "box";
  // Style of this demo.
  const double pitch = r.uniform(0.0, 12.0) * std::numbers::pi / 180;
  const double above = r.uniform(0.07, 0.13);
  double pinch_w = r.uniform(0.0, 1.0);  // 0 = power grasp .. 1 = pinch
  // A person grasps in one of a few styles, not anywhere between them.
  if (human) pinch_w = pinch_w < 0.5 ? 0.3 * pinch_w : 0.7 + 0.3 * pinch_w;
  const double closure = r.uniform(0.78, 1.0);
  const double thumb_pre = r.uniform(0.85, 1.0);
  const double speed = r.uniform(0.10, 0.18);
  const bool pause_on_way = r.uniform() < 0.45;
  const Eigen::Vector2d grasp_off(r.normal(0, 0.003), r.normal(0, 0.003));
  const double grasp_dz = r.uniform(0.002, 0.010);
  const Eigen::Vector2d place_off(r.normal(0, 0.012), r.normal(0, 0.012));
  const double release_h = r.uniform(0.055, 0.075);
  HandShape grasp = shapes::blend(shapes::power(), shapes::pinch(), pinch_w);
  for (int i = 0; i < kHandDof - 1; ++i) grasp[i] = std::clamp(grasp[i] * closure + r.normal(0, 0.03), 0.0, 1.0);
  grasp[5] = std::clamp(grasp[5] + r.normal(0, 0.04), 0.0, 1.0);
  // The regrasp while carrying (human hand): the grip tightens a little and the fingers not
  // holding the toy (ring and little in a pinch; in a power grasp the thumb's rotation) move.
  HandShape carry_grip = grasp;
  if (human) {
    Rng& hr = op->hand_rng();
    for (int i = 1; i < 3; ++i) carry_grip[i] = std::clamp(grasp[i] + hr.uniform(0.0, 0.06), 0.0, 1.0);
    if (pinch_w > 0.5) {
      for (int i = 3; i < 5; ++i) carry_grip[i] = std::clamp(grasp[i] + (hr.uniform() < 0.5 ? -1 : 1) * hr.uniform(0.2, 0.4), 0.0, 1.0);
    } else {
      carry_grip[5] = std::clamp(grasp[5] - hr.uniform(0.05, 0.15), 0.0, 1.0);
    }
  }
  HandShape pre = shapes::open(thumb_pre);
  pre[0] = r.uniform(0.05, 0.3);  // thumb already half flexed, out of the table's way
  for (int i = 1; i < 5; ++i) pre[i] = std::clamp(pre[i] + r.uniform(0.0, 0.15), 0.0, 1.0);
  // Release: fingers open wide and the thumb swings back out of opposition.
  HandShape release = shapes::open(thumb_pre - r.uniform(0.25, 0.45));
  for (int i = 1; i < 5; ++i) release[i] = std::clamp(release[i] + r.uniform(-0.05, 0.08), 0.0, 1.0);
  op->style_json() = {{"pitch_deg", pitch * 180 / std::numbers::pi}, {"approach_height", above},
                      {"pinch_weight", pinch_w},  {"closure", closure},
                      {"speed", speed},           {"pause_on_way", pause_on_way},
                      {"grasp_glove", grasp}};
  if (human) op->style_json()["carry_glove"] = carry_grip;

  auto toy_yaw = [=](const Cell& c) {
    if (!is_box) return 0.0;
    double yaw = body_state::yaw(c, toy);
    // The box's faces repeat every 90 degrees: pick the one closest to straight ahead.
    while (yaw > std::numbers::pi / 4) yaw -= std::numbers::pi / 2;
    while (yaw < -std::numbers::pi / 4) yaw += std::numbers::pi / 2;
    return yaw;
  };
  const double yaw_noise = r.normal(0, 0.08);
  const double carry_yaw = r.normal(0, 0.12);
  auto over_toy = [=](const Cell& c, double dz) {
    Eigen::Vector3d p = body_state::pos(c, toy);
    p.x() += grasp_off.x();
    p.y() += grasp_off.y();
    p.z() += dz;
    return grasp_pose(p, toy_yaw(c) + yaw_noise, pitch);
  };

  op->add({"react", r.uniform(0.3, 0.8), nullptr, pre});
  const int reach = op->add({"reach", 0, [=](const Cell& c, const Pose&) { return over_toy(c, above); }, pre});
  op->add({"descend", r.uniform(1.0, 1.6), [=](const Cell& c, const Pose&) { return over_toy(c, grasp_dz); }, pre});
  op->add({"close", r.uniform(0.6, 1.1), nullptr, grasp});
  op->add({"settle", r.uniform(0.2, 0.5), nullptr, grasp});
  const double lift = r.uniform(0.10, 0.14);
  op->add({"lift", r.uniform(1.0, 1.5),
           move_up(lift),
           grasp});
  // Did the toy come up with the hand? If not, open and try again.
  const double toy_h = layout[object]["size"][2];
  auto not_held = [=](const Cell& c) { return body_state::pos(c, toy).z() < toy_h + 0.03; };
  Segment check{"check_grasp", 0.3, nullptr, grasp};
  check.retry_if = not_held;
  check.retry_from = reach;
  op->add(check);
  if (pause_on_way) op->add({"pause", r.uniform(0.4, 1.0), nullptr, grasp, false});
  const double carry_h = r.uniform(0.13, 0.17);
  op->add({"carry", 0,
           [=](const Cell& c, const Pose&) {
             Eigen::Vector3d b = body_state::pos(c, bin);
             return grasp_pose({b.x() + place_off.x(), b.y() + place_off.y(), carry_h}, carry_yaw, pitch);
           },
           carry_grip, true, nullptr, speed * 0.75});
  Segment check2{"check_carry", 0.2, nullptr, carry_grip};
  check2.retry_if = not_held;  // dropped on the way
  check2.retry_from = reach;
  op->add(check2);
  op->add({"lower", r.uniform(0.7, 1.1),
           to_height(release_h),
           carry_grip});
  op->add({"release", r.uniform(0.5, 0.9), nullptr, release});
  // Tip the fingers up a little so a toy caught on the fingertips drops off.
  const double tip_up = r.uniform(0.25, 0.4);
  op->add({"tip", r.uniform(0.5, 0.8),
           [=](const Cell&, const Pose& s) {
             Pose g = s;
             Eigen::Vector3d axis = s.R().col(1);  // across the fingers
             g.q = (exp_rotation(-tip_up * axis) * s.q).normalized();
             g.p.z() += 0.01;
             return g;
           },
           release});
  op->add({"retreat", r.uniform(0.8, 1.2),
           move_up(0.10),
           release});
  op->add({"done", 0.6, nullptr, release});
  op->set_speed(speed);
  return op;
}

}  // namespace dq::sim::internal
