// open_jar ("Open Jar"): hook the lid with the fingers and twist it open, pressing down so
// the jar does not lift. The jar stands on the table (it can slide up if pulled; a mat
// keeps it from spinning); its lid turns on a hinge with thread friction.
// Phases: hook (the hand holds the lid), open (lid turned >= 90 degrees counter-clockwise
// seen from above, while the jar stayed down).
#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "core/error.h"
#include "sim/internal/operators.h"
#include "sim/internal/tasks.h"

namespace dq::sim::internal {
namespace {

constexpr double kOpenAngle = std::numbers::pi / 2;
constexpr double kMaxLift = 0.01;

class OpenJar : public Task {
 public:
  std::string name() const override { return "open_jar"; }
  std::string description() const override {
    return "hook the lid with the fingers and twist it open, pressing down so the jar does not lift";
  }
  std::vector<std::string> phases() const override { return {"hook", "open"}; }
  double time_limit() const override { return 50.0; }

  SceneSpec build(Rng& rng) override {
    xy_ = {rng.uniform(0.44, 0.54), rng.uniform(-0.12, 0.10)};
    lid_r_ = rng.uniform(0.020, 0.023);
    body_h_ = rng.uniform(0.050, 0.065);
    friction_ = rng.uniform(0.04, 0.08);
    SceneSpec s;
    s.assets =
        "    <material name=\"jar_glass\" rgba=\"0.65 0.8 0.85 1\" specular=\"0.5\"/>\n"
        "    <material name=\"jar_lid\" rgba=\"0.85 0.3 0.15 1\" specular=\"0.3\"/>\n"
        "    <material name=\"jar_mark\" rgba=\"0.95 0.95 0.95 1\"/>\n";
    s.worldbody = fmt::format(
        "    <body name=\"jar\" pos=\"{x:.4f} {y:.4f} 0\">\n"
        "      <joint name=\"jar_lift\" type=\"slide\" axis=\"0 0 1\" range=\"0 0.2\" limited=\"true\" damping=\"2\"/>\n"
        "      <geom name=\"jar_body\" type=\"cylinder\" size=\"{br:.4f} {bh2:.4f}\" pos=\"0 0 {bh2:.4f}\" material=\"jar_glass\" mass=\"0.4\"/>\n"
        "      <body name=\"lid\" pos=\"0 0 {bh:.4f}\">\n"
        "        <joint name=\"lid_turn\" type=\"hinge\" axis=\"0 0 1\" frictionloss=\"{fr:.4f}\" damping=\"0.02\"/>\n"
        "        <geom name=\"lid_geom\" type=\"cylinder\" size=\"{lr:.4f} 0.011\" pos=\"0 0 0.011\" material=\"jar_lid\" mass=\"0.05\" condim=\"4\" friction=\"1.6 0.05 0.001\"/>\n"
        "        <geom name=\"lid_mark\" type=\"box\" size=\"{mk:.4f} 0.003 0.0012\" pos=\"{mo:.4f} 0 0.0222\" material=\"jar_mark\" contype=\"0\" conaffinity=\"0\" mass=\"0.001\"/>\n"
        "      </body>\n"
        "    </body>\n",
        fmt::arg("x", xy_[0]), fmt::arg("y", xy_[1]), fmt::arg("br", lid_r_ - 0.002), fmt::arg("bh2", body_h_ / 2),
        fmt::arg("bh", body_h_), fmt::arg("fr", friction_), fmt::arg("lr", lid_r_), fmt::arg("mk", lid_r_ * 0.4),
        fmt::arg("mo", lid_r_ * 0.45));
    return s;
  }

  void bind(const Cell& cell) override {
    hand_ = cell.body("hand");
    lid_ = cell.body("lid");
    lid_q_ = cell.model()->jnt_qposadr[cell.joint("lid_turn")];
    lift_q_ = cell.model()->jnt_qposadr[cell.joint("jar_lift")];
  }

  double lid_angle(const Cell& c) const { return c.data()->qpos[lid_q_]; }
  double jar_lift(const Cell& c) const { return c.data()->qpos[lift_q_]; }

  bool phase_condition(int i, const Cell& cell) const override {
    int contacts = body_state::contacts_between(cell, hand_, lid_);
    if (i == 0) return contacts >= 2 && jar_lift(cell) < kMaxLift;
    return lid_angle(cell) >= kOpenAngle && jar_lift(cell) < kMaxLift;
  }

  nlohmann::json layout() const override {
    return {{"jar", {{"xy", xy_}, {"body_height", body_h_}, {"lid_radius", lid_r_}, {"thread_friction", friction_}}},
            {"open_angle_rad", kOpenAngle}};
  }
  nlohmann::json state(const Cell& cell) const override {
    return {{"lid_angle", lid_angle(cell)}, {"jar_lift", jar_lift(cell)},
            {"hand_contacts", body_state::contacts_between(cell, hand_, lid_)}};
  }

 private:
  std::array<double, 2> xy_{};
  double lid_r_ = 0.02, body_h_ = 0.06, friction_ = 0.1;
  int hand_ = -1, lid_ = -1, lid_q_ = -1, lift_q_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_open_jar() { return std::make_unique<OpenJar>(); }

namespace {
void plan_fixup(SegmentOperator& op, int check, int regrasp) { op.set_retry_target(check, regrasp); }
}  // namespace

// Scripted open_jar: palm down over the lid, hook it with the fingers and thumb, press
// down a little and twist counter-clockwise in two strokes, using the clutch in between to
// bring the wrist back (as the paper's operators do), then let go and lift away.
std::unique_ptr<ScriptedOperator> make_open_jar_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style) {
  auto op = std::make_unique<SegmentOperator>(cell, rng.split(), style);
  Rng& r = op->rng();
  const int lid = cell.body("lid");
  const double pitch = r.uniform(0.0, 10.0) * std::numbers::pi / 180;
  const double yaw0 = r.uniform(-0.95, -0.75);
  const double stroke1 = r.uniform(0.95, 1.15);
  const double stroke2 = r.uniform(0.75, 0.95);
  const double above = r.uniform(0.07, 0.12);
  const double press = r.uniform(0.010, 0.020);
  const double closure = r.uniform(0.80, 1.0);
  const double hook_w = r.uniform(0.0, 0.6);  // 0 = power wrap .. toward a looser hook
  const double speed = r.uniform(0.10, 0.16);
  const double grasp_dz = r.uniform(0.004, 0.010);
  HandShape pre = shapes::open(r.uniform(0.85, 1.0));
  pre[0] = r.uniform(0.05, 0.3);
  HandShape grip = shapes::blend(shapes::power(), shapes::pinch(), hook_w);
  for (int i = 0; i < kHandDof - 1; ++i) grip[i] = std::clamp(grip[i] * closure + r.normal(0, 0.03), 0.0, 1.0);
  HandShape release = shapes::open(pre[5] - r.uniform(0.25, 0.45));
  // Coming down onto the lid the thumb is turned only half way across the palm: turned fully it
  // meets the lid's rim first and spins the lid backwards (about 0.5 rad each time, undoing a
  // twist); the hook turns it across.
  HandShape down = pre;
  down[5] *= 0.5;
  op->set_speed(speed);
  op->style_json() = {{"pitch_deg", pitch * 180 / std::numbers::pi}, {"start_yaw", yaw0}, {"strokes", {stroke1, stroke2}},
                      {"press", press}, {"closure", closure}, {"grip_glove", grip}};
  auto lid_pos = [=](const Cell& c) { return body_state::pos(c, lid); };
  const double lid_top_off = 0.011;  // lid centre above its body origin
  op->add({"react", r.uniform(0.3, 0.8), nullptr, pre});
  op->add({"reach", 0,
           [=](const Cell& c, const Pose&) {
             Eigen::Vector3d p = lid_pos(c);
             p.z() += lid_top_off + above;
             return grasp_pose(p, yaw0, pitch);
           },
           pre});
  op->add({"descend", r.uniform(1.0, 1.5),
           [=](const Cell& c, const Pose&) {
             Eigen::Vector3d p = lid_pos(c);
             p.z() += lid_top_off + grasp_dz;
             return grasp_pose(p, yaw0, pitch);
           },
           down});
  op->add({"hook", r.uniform(0.7, 1.1), nullptr, grip});
  op->add({"press", r.uniform(0.3, 0.5),
           move_up(-press),
           grip});
  auto twist = [=](double angle) {
    return [=](const Cell& c, const Pose& s) {
      Pose g = s;
      Eigen::Vector3d centre = lid_pos(c);
      Eigen::AngleAxisd R(angle, Eigen::Vector3d::UnitZ());
      Eigen::Vector3d off = s.p - centre;
      off.z() = 0;
      g.p = centre + R * off;
      g.p.z() = s.p.z();
      g.q = (Eigen::Quaterniond(R) * s.q).normalized();
      return g;
    };
  };
  op->add({"twist", r.uniform(1.4, 2.0), twist(stroke1), grip});
  op->add({"regrip_controller", r.uniform(0.5, 0.9), nullptr, grip, false});
  op->add({"twist", r.uniform(1.2, 1.8), twist(stroke2), grip});
  // Not open yet? Like a person: let go, turn the wrist back, take hold again, twist more.
  const int lid_q = cell.model()->jnt_qposadr[cell.joint("lid_turn")];
  const double want = r.uniform(1.75, 1.95);
  Segment check{"check_open", 0.2, nullptr, grip};
  check.retry_if = [=](const Cell& c) { return c.data()->qpos[lid_q] < want; };
  const int check_i = op->add(check);
  op->add({"release", r.uniform(0.5, 0.8), nullptr, release});
  op->add({"retreat", r.uniform(0.8, 1.2),
           move_up(0.10),
           release});
  op->add({"done", 0.5, nullptr, release});
  Segment end{"end", 0.0};
  end.end = true;
  op->add(end);
  const int regrasp = op->add({"let_go", r.uniform(0.4, 0.6),
                               move_up(0.03),
                               release});
  const double back = r.uniform(0.8, 1.0);
  op->add({"turn_back", r.uniform(1.0, 1.4), twist(-back), release});
  op->add({"descend", r.uniform(0.5, 0.8),
           [=](const Cell& c, const Pose& s) {
             Pose g = s;
             g.p.z() = lid_pos(c).z() + lid_top_off + grasp_dz;
             return g;
           },
           down});
  op->add({"hook", r.uniform(0.6, 0.9), nullptr, grip});
  op->add({"press", r.uniform(0.3, 0.5),
           move_up(-press),
           grip});
  op->add({"twist", r.uniform(1.2, 1.8), twist(back + 0.1), grip});
  Segment again{"check_again", 0.05, nullptr, grip};
  again.retry_if = [](const Cell&) { return true; };
  again.retry_from = check_i;
  op->add(again);
  plan_fixup(*op, check_i, regrasp);
  op->set_max_retries(11);
  (void)task;
  return op;
}

}  // namespace dq::sim::internal
