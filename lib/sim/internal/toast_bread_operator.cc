// Scripted toast_bread demonstrations (the task: lib/sim/assets/toast_bread.yaml): reach over the
// slice standing in its rack with the palm down, pinch it, lift it out, carry it over the toaster's
// slot, lower it in and let go; then change the hand to a two-finger press (index and middle half
// bent, pointing down; the others tucked), bring those fingertips over the lever and push it down,
// hold, and come back up. Three hand poses in one demonstration, as the paper's Toast Bread.
#include <cmath>
#include <numbers>

#include "sim/internal/operators.h"
#include "sim/robot.h"

namespace dq::sim::internal {

namespace {

// The TCP pose at height z that holds the slice upright, its faces along the slot, with its
// bottom edge over the slot's middle (the toaster's origin is its floor plate's centre). The slice
// pivots in the pinch and hangs from the hand however it was taken, so the operator looks at it
// and turns the hand by what it takes to set it straight (the slice turns with the hand).
Pose slot_pose(const Cell& c, const Pose& now, double z, int slice, int toaster, double slice_h) {
  const Eigen::Vector3d t = body_state::pos(c, toaster);
  const Eigen::Quaterniond qs = body_state::quat(c, slice);
  const Eigen::Quaterniond up = Eigen::Quaterniond::FromTwoVectors(qs * Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitZ());
  const Eigen::Vector3d wx = (up * qs) * Eigen::Vector3d::UnitX();  // across the slice, once upright
  double dyaw = body_state::yaw(c, toaster) - std::atan2(wx.y(), wx.x());
  dyaw = std::remainder(dyaw, std::numbers::pi);  // a slice looks the same turned half around
  const Eigen::Quaterniond turn = Eigen::AngleAxisd(dyaw, Eigen::Vector3d::UnitZ()) * up;
  const Eigen::Vector3d bottom = body_state::pos(c, slice) - qs * Eigen::Vector3d(0, 0, slice_h);
  // Held where, in the hand's frame: from the hand's measured pose (under the slice's weight
  // and the carry it trails the command by millimetres).
  const Pose hand = c.tcp();
  const Eigen::Vector3d held = hand.R().transpose() * (bottom - hand.p);
  Pose g;
  g.q = (turn * now.q).normalized();
  const Eigen::Vector3d p = Eigen::Vector3d(t.x(), t.y(), 0) - g.R() * held;
  g.p = {p.x(), p.y(), z};
  return g;
}

// Where the pressing fingertips (index and middle) are relative to the TCP (hand frame) with the
// hand in `press`, from the hand's kinematics.
Eigen::Vector3d press_tips_in_hand(const HandShape& press) {
  std::array<double, kHandDof> q{};
  for (int i = 0; i < kHandDof; ++i) q[i] = glove_to_rad(i, press[i]);
  const HandKeypoints kp = hand_keypoints(q);
  return (kp.tip[1] + kp.tip[2]) / 2 - tcp_in_hand();
}

// The TCP pose that puts the pressing fingertips (`tips_local`) `dz` above the lever's top.
Pose lever_press_pose(const Cell& c, double dz, int lever, int toaster, double lever_off, double lever_h,
                      const Eigen::Vector3d& tips_local) {
  const Eigen::Vector3d l = body_state::pos(c, lever);
  Pose g = grasp_pose(Eigen::Vector3d::Zero(), body_state::yaw(c, toaster), 0.0);
  // Aimed a little short of the lever's middle (towards the robot): its far edge is 1 mm from the
  // toaster's wall, whose top is higher than the lever's, and the fingertips land about 1 cm
  // further along the fingers than the kinematics of the commanded shape says (measured).
  const Eigen::Vector3d ahead = g.R() * Eigen::Vector3d::UnitZ();  // along the fingers
  const Eigen::Vector3d target = Eigen::Vector3d(l.x(), l.y() + lever_off, l.z() + lever_h + dz) - 0.012 * Eigen::Vector3d(ahead.x(), ahead.y(), 0);
  g.p = target - g.R() * tips_local;
  return g;
}

// The height of the toaster's rim: the top of its highest box geom (the lever left out).
double toaster_rim_top(const Cell& c, int toaster, int lever) {
  const mjModel* m = c.model();
  double top = body_state::pos(c, toaster).z();
  for (int g = 0; g < m->ngeom; ++g) {
    int b = m->geom_bodyid[g];
    if (b == lever) continue;
    while (b > 0 && b != toaster) b = m->body_parentid[b];
    if (b == toaster && m->geom_type[g] == mjGEOM_BOX) top = std::max(top, c.data()->geom_xpos[3 * g + 2] + m->geom_size[3 * g + 2]);
  }
  return top;
}

// The pose `s` lowered into the slot as far as the fingers allow: the lowest fingertip a few
// millimetres above the rim, and at most until the slice's bottom is just above the slot's floor.
Pose lowered_into_slot(const Cell& c, const Pose& s, int slice, int toaster, int lever, double slice_h) {
  // The lowest fingertip (as the operator sees it now), capsule included, below the TCP.
  double lowest = 0;
  for (const char* tip : {"thumb_tip", "index_tip", "middle_tip", "ring_tip", "little_tip"}) {
    const int id = mj_name2id(c.model(), mjOBJ_SITE, tip);
    lowest = std::min(lowest, c.data()->site_xpos[3 * id + 2] - 0.009 - s.p.z());
  }
  const double floor_top = body_state::pos(c, toaster).z() + 0.006;
  const double bottom = body_state::pos(c, slice).z() - slice_h;
  Pose g = s;
  g.p.z() = std::max(s.p.z() - (bottom - (floor_top + 0.004)), toaster_rim_top(c, toaster, lever) + 0.005 - lowest);
  return g;
}

}  // namespace

std::unique_ptr<ScriptedOperator> make_toast_bread_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style,
                                                            const std::map<std::string, std::string>& roles) {
  auto op = std::make_unique<SegmentOperator>(cell, rng.split(), style);
  Rng& r = op->rng();
  const auto layout = task.layout();
  const std::string slice_name = roles.at("slice"), toaster_name = roles.at("toaster"), lever_name = roles.at("lever");
  const int slice = cell.body(slice_name);
  const int toaster = cell.body(toaster_name);
  const int lever = cell.body(lever_name);
  const double slice_h = layout[slice_name]["size"][2];  // half height
  const double lever_h = layout[lever_name]["size"][2];

  // Style of this demo.
  const double pitch = r.uniform(0.0, 10.0) * std::numbers::pi / 180;
  const double above = r.uniform(0.06, 0.09);
  const double closure = r.uniform(0.85, 1.0);
  const double pinch_w = r.uniform(0.6, 1.0);
  const double speed = r.uniform(0.10, 0.16);
  const double grasp_dz = r.uniform(0.012, 0.02);
  const Eigen::Vector2d grasp_off(r.normal(0, 0.002), r.normal(0, 0.003));
  const double carry_h = r.uniform(0.15, 0.17);
  const double press_depth = r.uniform(0.024, 0.028);
  const double lever_off = r.normal(0, 0.002);
  HandShape pre = shapes::open(r.uniform(0.85, 1.0));
  pre[0] = r.uniform(0.05, 0.25);
  HandShape grip = shapes::blend(shapes::power(), shapes::pinch(), pinch_w);
  for (int i = 0; i < kHandDof - 1; ++i) grip[i] = std::clamp(grip[i] * closure + r.normal(0, 0.02), 0.0, 1.0);
  // Letting go in the slot: the fingers and the thumb's flexion open, the thumb's rotation stays
  // (swinging it back out of opposition flicked the slice out over the slot's wall).
  HandShape release = shapes::open(grip[5]);
  release[0] = r.uniform(0.0, 0.1);
  // Two-finger press: index and middle half bent so their tips point down, the rest tucked.
  HandShape press = {r.uniform(0.75, 0.9), r.uniform(0.42, 0.5), r.uniform(0.42, 0.5), 0.95, 0.95, r.uniform(0.45, 0.6)};
  op->set_speed(speed);
  op->style_json() = {{"pitch_deg", pitch * 180 / std::numbers::pi}, {"closure", closure}, {"pinch_weight", pinch_w},
                      {"speed", speed}, {"grip_glove", grip}, {"press_glove", press}};

  const double yaw_noise = r.normal(0, 0.04);
  auto over_slice = [=](const Cell& c, double dz) {
    Eigen::Vector3d p = body_state::pos(c, slice);
    p.x() += grasp_off.x();
    p.y() += grasp_off.y();
    p.z() += dz;
    return grasp_pose(p, body_state::yaw(c, slice) + yaw_noise, pitch);
  };
  // Over the slot's middle at height z, the slice held upright (slot_pose).
  auto over_slot = [=](const Cell& c, const Pose& now, double z) { return slot_pose(c, now, z, slice, toaster, slice_h); };
  // Where the pressing fingertips are relative to the TCP (hand frame).
  const Eigen::Vector3d tips_local = press_tips_in_hand(press);
  // The TCP pose that puts those fingertips `dz` above the lever's top.
  auto press_pose = [=](const Cell& c, double dz) {
    return lever_press_pose(c, dz, lever, toaster, lever_off, lever_h, tips_local);
  };

  op->add({"react", r.uniform(0.3, 0.7), nullptr, pre});
  const int reach = op->add({"reach", 0, [=](const Cell& c, const Pose&) { return over_slice(c, above); }, pre});
  op->add({"descend", r.uniform(1.0, 1.5), [=](const Cell& c, const Pose&) { return over_slice(c, grasp_dz); }, pre});
  op->add({"close", r.uniform(0.6, 1.0), nullptr, grip});
  op->add({"settle", r.uniform(0.2, 0.4), nullptr, grip});
  op->add({"lift", r.uniform(1.0, 1.4),
           to_height(carry_h),
           grip});
  const double rest_z = body_state::pos(cell, slice).z();
  auto not_held = [=](const Cell& c) { return body_state::pos(c, slice).z() < rest_z + 0.04; };
  Segment check{"check_grasp", 0.3, nullptr, grip};
  check.retry_if = not_held;
  check.retry_from = reach;
  op->add(check);
  op->add({"carry", 0, [=](const Cell& c, const Pose& now) { return over_slot(c, now, carry_h); }, grip, true, nullptr, speed * 0.75});
  // Over the slot, a second look (the slice swings a little on the way) and a correction.
  op->add({"align", r.uniform(0.6, 0.9), [=](const Cell& c, const Pose& now) { return over_slot(c, now, carry_h); }, grip});
  Segment check2{"check_carry", 0.2, nullptr, grip};
  check2.retry_if = not_held;
  check2.retry_from = reach;
  op->add(check2);
  // Lower the slice into the slot, as far as the fingers allow: the fingertips stop a few
  // millimetres above the toaster's rim (the fingers on the slice's faces are as wide as the slot's
  // clearance), and at most until the slice's bottom is just above the slot's floor; let go there
  // and the slot guides the rest of the fall.
  op->add({"lower", r.uniform(1.2, 1.6),
           [=](const Cell& c, const Pose& s) { return lowered_into_slot(c, s, slice, toaster, lever, slice_h); }, grip});
  op->add({"release", r.uniform(0.5, 0.8), nullptr, release});
  op->add({"withdraw", r.uniform(0.8, 1.1),
           to_height(carry_h + 0.02),
           release});
  // The pose switch: the press shape forms on the way to the lever.
  op->add({"to_lever", 0, [=](const Cell& c, const Pose&) { return press_pose(c, 0.05); }, press});
  op->add({"approach", r.uniform(0.8, 1.1), [=](const Cell& c, const Pose&) { return press_pose(c, 0.008); }, press});
  op->add({"press", r.uniform(1.0, 1.4), [=](const Cell& c, const Pose&) { return press_pose(c, -press_depth); }, press});
  op->add({"hold", r.uniform(0.4, 0.7), nullptr, press});
  op->add({"rise", r.uniform(0.8, 1.1),
           move_up(0.08),
           press});
  op->add({"done", 0.5, nullptr, press});
  return op;
}

}  // namespace dq::sim::internal
