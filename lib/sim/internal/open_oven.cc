// open_oven ("Open Oven"): hook the fingers behind the door's handle and pull the door down
// past a threshold angle. The oven stands on the table facing the robot; its door turns on a
// hinge along its bottom edge, held closed by a spring (as a real oven's counterbalance), so
// the hand has to keep hold of the handle while the arm follows the handle's arc. The oven is
// a frame (floor, sides, a low back rail; no top or back wall, like a toy oven) so that the
// cell's cameras, which look back at the robot from behind the workspace, see the door.
// Phases: hook (fingers on the handle), open (door down >= 60 degrees).
#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "sim/internal/assets.h"
#include "sim/internal/operators.h"
#include "sim/internal/tasks.h"
#include "sim/mesh.h"
#include "sim/robot.h"
#include "sim/teleop.h"

namespace dq::sim::internal {
namespace {

constexpr double kOpenAngle = 60.0 * std::numbers::pi / 180;
constexpr double kDoorThick = 0.012;   // door slab thickness (m)
constexpr double kBarRadius = 0.008;   // handle bar (lib/sim/assets/oven_handle.obj: 140 mm long)
constexpr double kPostY = 0.062;       // the handle's posts, either side of the door's middle

// The handle's bar, a mesh file shipped in the program, read through assimp like any task object.
const Mesh& handle_bar() {
  static const Mesh m = [] {
    MeshOptions o;
    o.scale = 0.001;  // the file is in millimetres
    return load_mesh_from_memory(asset_oven_handle_obj(), "obj", "lib/sim/assets/oven_handle.obj", o);
  }();
  return m;
}
constexpr double kOvenDepth = 0.22;
constexpr double kFeet = 0.09;  // height of the hinge (the oven's floor, on its stand) above the table
// The hand turns with the door by this fraction of its angle (the hooked fingers roll on the
// bar for the rest): following it fully would point the fingers up at a low handle, out of reach.
constexpr double kWristFollow = 0.6;

class OpenOven : public Task {
 public:
  std::string name() const override { return "open_oven"; }
  std::string description() const override {
    return "hook the fingers behind the oven door's handle and pull the door down past 60 degrees";
  }
  std::vector<std::string> phases() const override { return {"hook", "open"}; }
  double time_limit() const override { return 40.0; }

  SceneSpec build(Rng& rng) override {
    front_x_ = rng.uniform(0.60, 0.66);
    y_ = rng.uniform(-0.10, 0.08);
    door_h_ = rng.uniform(0.13, 0.16);
    width_ = rng.uniform(0.24, 0.28);
    standoff_ = rng.uniform(0.032, 0.040);
    stiffness_ = rng.uniform(0.55, 0.75);  // N m/rad: above the door's weight (about 0.45 N m/rad), so it stays shut
    friction_ = rng.uniform(0.02, 0.05);
    yaw_ = rng.uniform(-0.12, 0.12);
    const double h = kFeet + door_h_ + 0.015;  // oven height
    const double w2 = width_ / 2, d2 = kOvenDepth / 2, t = 0.006;
    SceneSpec s;
    s.assets = mjcf_mesh_asset("oven_handle_bar", handle_bar()) +
        "    <material name=\"oven_body\" rgba=\"0.78 0.78 0.76 1\" specular=\"0.3\"/>\n"
        "    <material name=\"oven_door\" rgba=\"0.15 0.15 0.17 1\" specular=\"0.6\"/>\n"
        "    <material name=\"oven_handle\" rgba=\"0.85 0.85 0.88 1\" specular=\"0.8\"/>\n";
    // The oven's frame: origin at the hinge line's middle, x into the oven, z up; yawed about z.
    s.worldbody = fmt::format(
        "    <body name=\"oven\" pos=\"{x:.4f} {y:.4f} 0\" euler=\"0 0 {yaw:.4f}\">\n"
        "      <geom name=\"oven_floor\" type=\"box\" size=\"{d2:.4f} {w2:.4f} {f2:.4f}\" pos=\"{d2:.4f} 0 {f2:.4f}\" material=\"oven_body\"/>\n"
        "      <geom name=\"oven_back\" type=\"box\" size=\"{t:.4f} {w2:.4f} {r2:.4f}\" pos=\"{back:.4f} 0 {r2:.4f}\" material=\"oven_body\"/>\n"
        "      <geom name=\"oven_left\" type=\"box\" size=\"{d2:.4f} {t:.4f} {h2:.4f}\" pos=\"{d2:.4f} {w2:.4f} {h2:.4f}\" material=\"oven_body\"/>\n"
        "      <geom name=\"oven_right\" type=\"box\" size=\"{d2:.4f} {t:.4f} {h2:.4f}\" pos=\"{d2:.4f} {nw2:.4f} {h2:.4f}\" material=\"oven_body\"/>\n"
        "      <body name=\"door\" pos=\"0 0 {feet:.4f}\">\n"
        "        <joint name=\"door_hinge\" type=\"hinge\" axis=\"0 -1 0\" range=\"0 1.55\" limited=\"true\" stiffness=\"{k:.4f}\" springref=\"0\" damping=\"0.05\" frictionloss=\"{fr:.4f}\"/>\n"
        "        <geom name=\"door_slab\" type=\"box\" size=\"{dt2:.4f} {dw2:.4f} {dh2:.4f}\" pos=\"{ndt2:.4f} 0 {dh2:.4f}\" material=\"oven_door\" mass=\"0.5\"/>\n"
        "        <body name=\"handle\" pos=\"{hx:.4f} 0 {hz:.4f}\">\n"
        "          <geom name=\"handle_bar\" type=\"mesh\" mesh=\"oven_handle_bar\" material=\"oven_handle\" mass=\"0.05\" friction=\"1.2 0.02 0.001\"/>\n"
        "          <geom name=\"handle_post_l\" type=\"cylinder\" fromto=\"0 {bl:.4f} 0 {post:.4f} {bl:.4f} 0\" size=\"0.005\" material=\"oven_handle\" mass=\"0.01\"/>\n"
        "          <geom name=\"handle_post_r\" type=\"cylinder\" fromto=\"0 {nbl:.4f} 0 {post:.4f} {nbl:.4f} 0\" size=\"0.005\" material=\"oven_handle\" mass=\"0.01\"/>\n"
        "        </body>\n"
        "      </body>\n"
        "    </body>\n",
        fmt::arg("x", front_x_), fmt::arg("y", y_), fmt::arg("yaw", yaw_), fmt::arg("d2", d2), fmt::arg("w2", w2),
        fmt::arg("nw2", -w2), fmt::arg("f2", kFeet / 2), fmt::arg("t", t), fmt::arg("r2", (kFeet + 0.03) / 2),
        fmt::arg("h2", h / 2), fmt::arg("back", kOvenDepth - t), fmt::arg("feet", kFeet), fmt::arg("k", stiffness_),
        fmt::arg("fr", friction_), fmt::arg("dt2", kDoorThick / 2), fmt::arg("dw2", w2 - 0.004),
        fmt::arg("dh2", door_h_ / 2), fmt::arg("ndt2", -kDoorThick / 2 - 0.001),
        fmt::arg("hx", -kDoorThick - 0.001 - standoff_), fmt::arg("hz", door_h_ - 0.025),
        fmt::arg("bl", kPostY), fmt::arg("nbl", -kPostY),
        fmt::arg("post", standoff_));
    return s;
  }

  void bind(const Cell& cell) override {
    hand_ = cell.body("hand");
    handle_ = cell.body("handle");
    door_q_ = cell.model()->jnt_qposadr[cell.joint("door_hinge")];
  }

  double door_angle(const Cell& c) const { return c.data()->qpos[door_q_]; }

  bool phase_condition(int i, const Cell& cell) const override {
    if (i == 0) return body_state::contacts_between(cell, hand_, handle_) >= 2;
    return door_angle(cell) >= kOpenAngle;
  }

  nlohmann::json layout() const override {
    return {{"oven",
             {{"front_xy", {front_x_, y_}}, {"yaw", yaw_}, {"door_height", door_h_}, {"width", width_},
              {"handle_standoff", standoff_}, {"door_spring", stiffness_}, {"hinge_friction", friction_}}},
            {"open_angle_rad", kOpenAngle}};
  }
  nlohmann::json state(const Cell& cell) const override {
    return {{"door_angle", door_angle(cell)}, {"hand_contacts", body_state::contacts_between(cell, hand_, handle_)}};
  }

 private:
  double front_x_ = 0.62, y_ = 0, door_h_ = 0.14, width_ = 0.26, standoff_ = 0.035, stiffness_ = 0.3,
         friction_ = 0.03, yaw_ = 0;
  int hand_ = -1, handle_ = -1, door_q_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_open_oven() { return std::make_unique<OpenOven>(); }

// Scripted open_oven: palm down with the fingers pointing at the door, curled into a hook (the
// fingertips pointing down, the thumb out of the way); come down so the fingertips go into the
// gap between the handle and the door, curl them tighter behind the bar and pull: the hand
// follows the handle's arc about the hinge (turning with the door) in two strokes, with the
// clutch released between them to bring the controller back. If the door is not down far
// enough, take hold again and pull more.
std::unique_ptr<ScriptedOperator> make_open_oven_operator(const Task& task, const Cell& cell, Rng rng, HandStyle style) {
  auto op = std::make_unique<SegmentOperator>(cell, rng.split(), style);
  Rng& r = op->rng();
  const int handle = cell.body("handle"), door = cell.body("door");
  const int door_q = cell.model()->jnt_qposadr[cell.joint("door_hinge")];
  const double pitch = r.uniform(-4.0, 4.0) * std::numbers::pi / 180;
  const double above = r.uniform(0.06, 0.10);
  const double drop = r.uniform(0.0, 0.006);     // TCP this far below the bar's centre when hooked
  const double across = r.uniform(-0.003, 0.003);  // fingertips off the gap's middle
  const double closure = r.uniform(0.85, 1.0);
  const double stroke1 = r.uniform(0.55, 0.75);
  const double stroke2 = r.uniform(0.55, 0.70);
  const double speed = r.uniform(0.10, 0.16);
  // The hook: proximal phalanges about 45 degrees, distal ones pointing down.
  HandShape pre = shapes::hook();
  for (int i = 1; i < kHandDof - 1; ++i) pre[i] = r.uniform(0.47, 0.53);
  HandShape grip = pre;
  for (int i = 1; i < kHandDof - 1; ++i) grip[i] = std::clamp(0.72 * closure + r.normal(0, 0.02), 0.0, 1.0);
  HandShape release = pre;
  for (int i = 1; i < kHandDof - 1; ++i) release[i] = 0.3;
  // Where the hooked fingers are (hand frame): their distal links hang about 0.149 m along the
  // fingers, i.e. this far ahead of the TCP (0.135 m along them).
  const double tips_ahead = hand_keypoints([&] {
                              std::array<double, kHandDof> q;
                              for (int i = 0; i < kHandDof; ++i) q[i] = glove_to_rad(i, pre[i]);
                              return q;
                            }())
                                .distal[1]
                                .z() -
                            tcp_in_hand().z();
  op->set_speed(speed);
  op->style_json() = {{"pitch_deg", pitch * 180 / std::numbers::pi}, {"drop", drop}, {"across", across},
                      {"strokes", {stroke1, stroke2}}, {"closure", closure}, {"grip_glove", grip}};
  // The hinge line's middle and the oven's facing, as the operator sees them.
  auto hinge = [=](const Cell& c) { return body_state::pos(c, door); };
  auto facing = [=](const Cell& c) { return body_state::yaw(c, door); };  // its x axis: into the oven, door closed
  // The hook pose for the handle where it is now: fingertips in the middle of the handle-door gap.
  auto hook_pose = [=](const Cell& c, double up) {
    const Eigen::Quaterniond qd = body_state::quat(c, door);
    const Eigen::Vector3d bar_local = qd.conjugate() * (body_state::pos(c, handle) - hinge(c));
    const double standoff = -bar_local.x() - kDoorThick - 0.001;  // bar centre to the door's face
    const double gap_mid = (standoff + kBarRadius) / 2 + across;  // from the bar centre, into the oven
    const double open = c.data()->qpos[door_q];
    const Eigen::AngleAxisd R(kWristFollow * open, Eigen::Vector3d(std::sin(facing(c)), -std::cos(facing(c)), 0));
    Pose closed = grasp_pose(Eigen::Vector3d::Zero(), facing(c), pitch);
    Pose g;
    g.q = (Eigen::Quaterniond(R) * closed.q).normalized();
    // Offsets in the door's frame (x into the oven, z up the door), turned with it.
    g.p = body_state::pos(c, handle) + qd * Eigen::Vector3d(gap_mid - tips_ahead, 0, up - drop);
    return g;
  };
  // Turn the TCP about the hinge line so the handle comes down toward the robot by `angle`.
  auto pull = [=](double angle) {
    return [=](const Cell& c, const Pose& s) {
      const double yaw = facing(c);
      const Eigen::Vector3d axis(std::sin(yaw), -std::cos(yaw), 0);
      const Eigen::AngleAxisd R(angle, axis);
      const Eigen::Vector3d h = hinge(c);
      Pose g;
      g.p = h + R * (s.p - h);
      g.q = (Eigen::Quaterniond(Eigen::AngleAxisd(kWristFollow * angle, axis)) * s.q).normalized();
      return g;
    };
  };
  op->add({"react", r.uniform(0.3, 0.8), nullptr, pre});
  op->add({"reach", 0, [=](const Cell& c, const Pose&) { return hook_pose(c, above); }, pre});
  op->add({"descend", r.uniform(1.0, 1.4), [=](const Cell& c, const Pose&) { return hook_pose(c, 0); }, pre});
  op->add({"hook", r.uniform(0.6, 0.9), nullptr, grip});
  op->add({"pull", r.uniform(1.4, 2.0), pull(stroke1), grip});
  op->add({"regrip_controller", r.uniform(0.4, 0.8), nullptr, grip, false});
  op->add({"pull", r.uniform(1.2, 1.8), pull(stroke2), grip});
  const double want = kOpenAngle + r.uniform(0.08, 0.15);
  Segment check{"check_open", 0.2, nullptr, grip};
  check.retry_if = [=](const Cell& c) { return c.data()->qpos[door_q] < want; };
  const int check_i = op->add(check);
  op->add({"release", r.uniform(0.4, 0.7), nullptr, release});
  op->add({"retreat", r.uniform(0.8, 1.2),
           move_up(0.08),
           release});
  op->add({"done", 0.5, nullptr, release});
  Segment end{"end", 0.0};
  end.end = true;
  op->add(end);
  // Lost the handle: open the hand, move up over the handle where it is now, hook again, pull on.
  const int regrasp = op->add({"let_go", r.uniform(0.3, 0.5), nullptr, pre});
  op->add({"reach", 0, [=](const Cell& c, const Pose&) { return hook_pose(c, above * 0.6); }, pre});
  op->add({"descend", r.uniform(0.7, 1.0), [=](const Cell& c, const Pose&) { return hook_pose(c, 0); }, pre});
  op->add({"hook", r.uniform(0.5, 0.8), nullptr, grip});
  op->add({"pull", r.uniform(1.2, 1.8), [=](const Cell& c, const Pose& s) {
             return pull(std::max(0.2, want + 0.1 - c.data()->qpos[door_q]))(c, s);
           }, grip});
  Segment again{"check_again", 0.05, nullptr, grip};
  again.retry_if = [](const Cell&) { return true; };
  again.retry_from = check_i;
  op->add(again);
  op->set_retry_target(check_i, regrasp);
  op->set_max_retries(5);
  (void)task;
  return op;
}

}  // namespace dq::sim::internal
