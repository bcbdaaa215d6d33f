// pour ("Pour Rice"): grasp a cup holding small grains from the side, carry it over a bowl and
// turn it over (>= 90 degrees, a large rotation: the arm's controller takes it in pi/16 steps)
// so the grains run into the bowl, turn it back and set it down.
// Phases: grasp (the cup held, lifted off its stand), pour (at least 70% of the grains in the bowl).
// The fraction of grains in the bowl is reported in the task's state.
#include <fmt/format.h>

#include <cmath>
#include <memory>
#include <numbers>

#include "sim/internal/operators.h"
#include "sim/internal/tasks.h"

namespace dq::sim::internal {
namespace {

constexpr int kGrains = 10;
constexpr double kGrainR = 0.0065;
constexpr double kCupR = 0.030, kCupWall = 0.004;
constexpr int kCupStaves = 12;
constexpr double kBowlInner = 0.065, kBowlWall = 0.05, kBowlThick = 0.008;
constexpr double kPourFraction = 0.7;
// The cup stands on a block this high (a shelf): grasped from the side at table height, the
// arm's wrist would be down on the table.
constexpr double kStandH = 0.07;
// The side the hand grasps the cup from: +1 from -y (the palm faces +y), -1 from +y. The bowl is
// on the other side of the cup, where the rolled cup's mouth points.
constexpr double kSide = -1;

class Pour : public Task {
 public:
  std::string name() const override { return "pour"; }
  std::string description() const override {
    return "grasp the cup of grains from the side, pour them into the bowl (turn it over), set it down";
  }
  std::vector<std::string> phases() const override { return {"grasp", "pour"}; }
  double time_limit() const override { return 45.0; }

  SceneSpec build(Rng& rng) override {
    cup_xy_ = {rng.uniform(0.42, 0.52), kSide * rng.uniform(0.00, 0.08)};
    cup_h_ = rng.uniform(0.080, 0.095);
    bowl_xy_ = {rng.uniform(0.44, 0.54), kSide * rng.uniform(-0.22, -0.16)};
    SceneSpec s;
    s.assets =
        "    <material name=\"cup\" rgba=\"0.9 0.9 0.85 1\" specular=\"0.4\"/>\n"
        "    <material name=\"grain\" rgba=\"0.95 0.85 0.55 1\"/>\n"
        "    <material name=\"bowl\" rgba=\"0.3 0.55 0.4 1\" specular=\"0.2\"/>\n";
    std::string cup = fmt::format(
        "    <body name=\"stand\" pos=\"{0:.4f} {1:.4f} 0\">\n"
        "      <geom name=\"stand_geom\" type=\"box\" size=\"0.045 0.045 {3:.4f}\" pos=\"0 0 {3:.4f}\" material=\"bowl\"/>\n"
        "    </body>\n"
        "    <body name=\"cup\" pos=\"{0:.4f} {1:.4f} {4:.4f}\">\n"
        "      <freejoint name=\"cup_free\"/>\n"
        "      <geom name=\"cup_bottom\" type=\"cylinder\" size=\"{2:.4f} 0.003\" pos=\"0 0 0.003\" material=\"cup\" mass=\"0.03\"/>\n",
        cup_xy_[0], cup_xy_[1], kCupR, kStandH / 2, kStandH + 0.0005);
    const double stave_w = kCupR * std::numbers::pi / kCupStaves * 1.08;  // half width: staves overlap a little
    for (int k = 0; k < kCupStaves; ++k) {
      const double a = 2 * std::numbers::pi * k / kCupStaves;
      const double rc = kCupR - kCupWall / 2;
      cup += fmt::format(
          "      <geom name=\"cup_wall{}\" type=\"box\" size=\"{:.4f} {:.4f} {:.4f}\" pos=\"{:.5f} {:.5f} {:.4f}\" "
          "euler=\"0 0 {:.5f}\" material=\"cup\" mass=\"0.005\" friction=\"1.2 0.02 0.002\"/>\n",
          k, kCupWall / 2, stave_w, cup_h_ / 2, rc * std::cos(a), rc * std::sin(a), cup_h_ / 2, a);
    }
    cup += "    </body>\n";
    s.worldbody = cup;
    // The grains: two layers of five (one in the middle, four around), resting on the cup's floor.
    for (int i = 0; i < kGrains; ++i) {
      const int layer = i / 5, k = i % 5;
      const double rr = k == 0 ? 0.0 : 0.0135;
      const double a = std::numbers::pi / 2 * k + 0.4 * layer;
      s.worldbody += fmt::format(
          "    <body name=\"grain{0}\" pos=\"{1:.5f} {2:.5f} {3:.5f}\">\n"
          "      <freejoint name=\"grain{0}_free\"/>\n"
          "      <geom type=\"sphere\" size=\"{4:.4f}\" material=\"grain\" mass=\"0.003\" friction=\"0.6 0.01 0.001\"/>\n"
          "    </body>\n",
          i, cup_xy_[0] + rr * std::cos(a), cup_xy_[1] + rr * std::sin(a), kStandH + 0.0065 + kGrainR + layer * 2.05 * kGrainR,
          kGrainR);
    }
    s.worldbody += mjcf_open_box("bowl", bowl_xy_[0], bowl_xy_[1], kBowlInner, kBowlWall, kBowlThick, "bowl");
    return s;
  }

  void bind(const Cell& cell) override {
    hand_ = cell.body("hand");
    cup_ = cell.body("cup");
    bowl_ = cell.body("bowl");
    stand_geom_ = cell.geom("stand_geom");
    grains_.clear();
    for (int i = 0; i < kGrains; ++i) grains_.push_back(cell.body(fmt::format("grain{}", i)));
  }

  int grains_in_bowl(const Cell& c) const {
    const Eigen::Vector3d b = body_state::pos(c, bowl_);
    int n = 0;
    for (int g : grains_) {
      const Eigen::Vector3d p = body_state::pos(c, g);
      n += std::abs(p.x() - b.x()) < kBowlInner && std::abs(p.y() - b.y()) < kBowlInner && p.z() < kBowlWall;
    }
    return n;
  }

  bool phase_condition(int i, const Cell& cell) const override {
    if (i == 0) {
      return body_state::contacts_between(cell, hand_, cup_) >= 2 && !body_state::touching(cell, stand_geom_, cup_) &&
             body_state::pos(cell, cup_).z() > kStandH + 0.03;
    }
    return grains_in_bowl(cell) >= std::ceil(kPourFraction * kGrains);
  }

  nlohmann::json layout() const override {
    return {{"cup", {{"xy", cup_xy_}, {"height", cup_h_}, {"radius", kCupR}, {"grains", kGrains}}},
            {"bowl", {{"xy", bowl_xy_}, {"inner_half_width", kBowlInner}, {"wall_height", kBowlWall}}},
            {"pour_fraction", kPourFraction}};
  }
  nlohmann::json state(const Cell& cell) const override {
    const Eigen::Vector3d up = body_state::quat(cell, cup_) * Eigen::Vector3d::UnitZ();
    return {{"grains_in_bowl", grains_in_bowl(cell)}, {"grains", kGrains},
            {"fraction_in_bowl", static_cast<double>(grains_in_bowl(cell)) / kGrains},
            {"cup_tilt_rad", std::acos(std::clamp(up.z(), -1.0, 1.0))},
            {"hand_contacts", body_state::contacts_between(cell, hand_, cup_)}};
  }

 private:
  std::array<double, 2> cup_xy_{}, bowl_xy_{};
  double cup_h_ = 0.09;
  int hand_ = -1, cup_ = -1, bowl_ = -1, stand_geom_ = -1;
  std::vector<int> grains_;
};

}  // namespace

std::unique_ptr<Task> make_pour() { return std::make_unique<Pour>(); }

// Scripted pour: the hand comes from the robot's right with the palm facing the cup, closes
// around it (a power grasp, the thumb opposite the fingers), lifts, carries it over the bowl,
// rolls the wrist (about the fingers' axis) past 90 degrees so the cup's mouth turns toward the
// bowl, holds while the grains run out, rolls back, returns the cup and lets go.
std::unique_ptr<ScriptedOperator> make_pour_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style) {
  auto op = std::make_unique<SegmentOperator>(cell, rng.split(), style);
  Rng& r = op->rng();
  const auto layout = task.layout();
  const double cup_h = layout["cup"]["height"];
  const int cup = cell.body("cup"), bowl = cell.body("bowl");
  const double yaw = r.uniform(-0.12, 0.12);
  const double grasp_z = cup_h * r.uniform(0.42, 0.55);
  const double side = r.uniform(0.09, 0.12);  // start this far out to the side
  const double pour1 = r.uniform(0.9, 1.1), pour2 = r.uniform(0.85, 1.0);  // rad, two strokes (110-120 degrees)
  const double over = r.uniform(0.065, 0.085);  // cup centre this far short of the bowl's middle (its mouth tips toward it; the grains run on past the rim)
  const double carry_z = r.uniform(0.17, 0.20);
  const double closure = r.uniform(0.85, 1.0);
  const double speed = r.uniform(0.10, 0.15);
  HandShape pre = shapes::open(r.uniform(0.85, 1.0));
  pre[0] = r.uniform(0.05, 0.25);
  HandShape grip = shapes::power();
  for (int i = 0; i < kHandDof - 1; ++i) grip[i] = std::clamp(grip[i] * closure + r.normal(0, 0.02), 0.0, 1.0);
  HandShape release = shapes::open(pre[5] - r.uniform(0.2, 0.35));
  op->set_speed(speed);
  op->style_json() = {{"yaw", yaw}, {"grasp_height", grasp_z}, {"strokes", {pour1, pour2}}, {"carry_height", carry_z},
                      {"closure", closure}, {"grip_glove", grip}};
  // Palm facing +y (toward the cup), fingers forward: the palm-down pose rolled 90 degrees.
  auto side_pose = [=](const Eigen::Vector3d& p) {
    Pose g;
    g.p = p;
    g.q = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(kSide * std::numbers::pi / 2, Eigen::Vector3d::UnitX()) *
                             Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitY()));
    return g;
  };
  const Eigen::Vector3d out = kSide * Eigen::Vector3d(-std::sin(yaw), std::cos(yaw), 0);  // from the hand toward the cup
  auto cup_pos = [=](const Cell& c) { return body_state::pos(c, cup); };
  // Rolls the wrist about the fingers' axis through the TCP (the cup's mouth turns toward -y).
  auto roll = [=](double angle) {
    return [=](const Cell&, const Pose& s) {
      Pose g = s;
      const Eigen::Vector3d axis = kSide * Eigen::Vector3d(std::cos(yaw), std::sin(yaw), 0);
      g.q = (Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis)) * s.q).normalized();
      return g;
    };
  };
  // The TCP 1 cm behind the cup's axis (toward the wrist): the thumb, turned across the palm,
  // then passes the cup's near side with room to spare. Centred on the axis it cleared the cup by
  // about 2 mm, and in 14 of seeds 0-149 knocked it over on the way in or tipped it as the fingers
  // closed.
  const Eigen::Vector3d fwd(std::cos(yaw), std::sin(yaw), 0);
  const double ahead = -0.010;
  auto start = std::make_shared<Eigen::Vector3d>();  // where the cup stood (set when the reach starts)
  op->add({"react", r.uniform(0.3, 0.7), nullptr, pre});
  op->add({"reach", 0,
           [=](const Cell& c, const Pose&) {
             *start = cup_pos(c);
             Eigen::Vector3d p = cup_pos(c) - side * out + ahead * fwd;
             p.z() += grasp_z + 0.03;
             return side_pose(p);
           },
           pre});
  op->add({"approach", r.uniform(1.0, 1.4),
           [=](const Cell& c, const Pose&) {
             Eigen::Vector3d p = cup_pos(c) + ahead * fwd;
             p.z() += grasp_z;
             return side_pose(p);
           },
           pre});
  op->add({"grasp", r.uniform(0.7, 1.0), nullptr, grip});
  op->add({"lift", r.uniform(0.8, 1.2),
           move_up(0.10),
           grip});
  op->add({"carry", 0,
           [=](const Cell& c, const Pose& s) {
             Pose g = s;
             g.p = body_state::pos(c, bowl) + over * out;
             g.p.z() = carry_z;
             return g;
           },
           grip});
  op->add({"pour", r.uniform(1.2, 1.6), roll(pour1), grip});
  op->add({"regrip_controller", r.uniform(0.4, 0.7), nullptr, grip, false});
  op->add({"pour", r.uniform(1.0, 1.4), roll(pour2), grip});
  op->add({"hold", r.uniform(1.2, 1.8), nullptr, grip});
  op->add({"turn_back", r.uniform(1.4, 2.0), roll(-(pour1 + pour2)), grip});
  op->add({"return", 0,
           [=](const Cell&, const Pose& s) {
             Pose g = s;
             g.p = *start + ahead * fwd;
             g.p.z() += grasp_z + 0.03;
             return g;
           },
           grip});
  op->add({"set_down", r.uniform(0.8, 1.1),
           move_up(-0.028),
           grip});
  op->add({"release", r.uniform(0.5, 0.8), nullptr, release});
  op->add({"withdraw", r.uniform(0.8, 1.2),
           [=](const Cell&, const Pose& s) {
             Pose g = s;
             g.p -= 0.08 * out;
             return g;
           },
           release});
  return op;
}

}  // namespace dq::sim::internal
