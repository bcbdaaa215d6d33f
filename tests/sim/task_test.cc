// Task success detectors, checked on constructed states.
#include "sim/task.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <numbers>

#include "core/error.h"
#include "sim/teleop.h"

#include "sim/cell.h"
#include "sim/episode_runner.h"
#include "sim/teleop.h"

namespace dq::sim {
namespace {

struct Scene {
  std::unique_ptr<Task> task;
  std::unique_ptr<Cell> cell;
  explicit Scene(const std::string& name, uint64_t seed = 2) {
    task = make_task(name);
    Rng rng(seed, 1);
    SceneSpec s = task->build(rng);
    CellOptions o;
    o.cameras.clear();
    cell = std::make_unique<Cell>(s, o);
    task->bind(*cell);
    cell->reset(arm_home(), {}, 0.3);
  }
  // Moves a free body to p (identity orientation) and lets it settle.
  void place_free(const std::string& joint, const Eigen::Vector3d& p, double settle) {
    const mjModel* m = cell->model();
    int j = cell->joint(joint);
    double* q = cell->data()->qpos + m->jnt_qposadr[j];
    q[0] = p.x(), q[1] = p.y(), q[2] = p.z(), q[3] = 1, q[4] = q[5] = q[6] = 0;
    double* v = cell->data()->qvel + m->jnt_dofadr[j];
    for (int i = 0; i < 6; ++i) v[i] = 0;
    mj_forward(m, cell->data());
    cell->step_physics(static_cast<int>(settle / m->opt.timestep));
  }
};

TEST(Tasks, KnownNamesAndUnknownName) {
  for (const auto& n : task_names()) {
    auto t = make_task(n);
    EXPECT_EQ(t->name(), n);
    EXPECT_GE(t->phases().size(), 2u);
    EXPECT_GT(t->time_limit(), 0);
  }
  EXPECT_THROW(make_task("juggle"), dq::UsageError);
}

TEST(Tasks, LayoutDependsOnSeed) {
  auto a = make_task("pick_place"), b = make_task("pick_place"), c = make_task("pick_place");
  Rng ra(1, 1), rb(1, 1), rc(2, 1);
  a->build(ra), b->build(rb), c->build(rc);
  EXPECT_EQ(a->layout(), b->layout());
  EXPECT_NE(a->layout(), c->layout());
}

// dq collect (EpisodeRunner) and dq eval / deploy (the sim backend) both build the scene with
// make_task_cell: for every task, seed s gives one layout, and another seed another.
TEST(Tasks, EveryTaskLaysOutTheSameSceneForTheSameSeed) {
  CellOptions o;
  o.cameras.clear();
  for (const auto& n : task_names()) {
    auto a = make_task_cell(n, 7, o), b = make_task_cell(n, 7, o), c = make_task_cell(n, 8, o);
    EXPECT_EQ(a.task->layout(), b.task->layout()) << n;
    EXPECT_NE(a.task->layout(), c.task->layout()) << n;
    EXPECT_EQ(a.cell->model()->nbody, b.cell->model()->nbody) << n;
  }
}

TEST(PickPlace, InitialStateReachesNoPhase) {
  Scene s("pick_place");
  EXPECT_FALSE(s.task->phase_condition(0, *s.cell));
  EXPECT_FALSE(s.task->phase_condition(1, *s.cell));
}

TEST(PickPlace, ToyRestingInBinIsPlacedButNotGrasped) {
  Scene s("pick_place");
  Eigen::Vector3d bin = body_state::pos(*s.cell, s.cell->body("bin"));
  s.place_free("toy_free", bin + Eigen::Vector3d(0.01, -0.01, 0.06), 1.0);
  EXPECT_TRUE(s.task->phase_condition(1, *s.cell));
  EXPECT_FALSE(s.task->phase_condition(0, *s.cell));  // nobody holds it
  // In order: place cannot count before grasp.
  PhaseTracker tr(*s.task);
  for (int k = 0; k < 10; ++k) tr.update(*s.cell, k);
  EXPECT_EQ(tr.reached(), 0);
}

TEST(PickPlace, ToyNextToBinOrFallingIsNotPlaced) {
  Scene s("pick_place");
  Eigen::Vector3d bin = body_state::pos(*s.cell, s.cell->body("bin"));
  s.place_free("toy_free", bin + Eigen::Vector3d(0.0, -0.13, 0.05), 1.0);  // on the table beside it
  EXPECT_FALSE(s.task->phase_condition(1, *s.cell));
  s.place_free("toy_free", bin + Eigen::Vector3d(0.0, 0.0, 0.30), 0.05);  // still in the air
  EXPECT_FALSE(s.task->phase_condition(1, *s.cell));
  EXPECT_FALSE(s.task->phase_condition(0, *s.cell));  // lifted, but not by the hand
}

TEST(PickPlace, ToyHeldByTheHandAboveTheTableIsGrasped) {
  Scene s("pick_place");
  Cell& c = *s.cell;
  int toy = c.body("toy");
  Eigen::Vector3d p = body_state::pos(c, toy);
  Pose g;
  g.q = Eigen::Quaterniond(Eigen::AngleAxisd(3.14159265 / 2, Eigen::Vector3d::UnitY()));
  g.p = p + Eigen::Vector3d(0, 0, 0.006);
  Pose above = g;
  above.p.z() += 0.10;
  auto drive = [&](const Pose& target, const std::array<double, 6>& glove, int n) {
    std::array<double, 6> h;
    for (int i = 0; i < 6; ++i) h[i] = glove_to_rad(i, glove[i]);
    for (int k = 0; k < n; ++k) {
      c.command_tcp(target);
      c.command_hand(h);
      c.step();
    }
  };
  const std::array<double, 6> open = {0.2, 0.1, 0.1, 0.1, 0.1, 0.9}, grip = {0.95, 0.9, 0.9, 0.9, 0.9, 0.93};
  drive(above, open, 30);
  drive(g, open, 25);
  EXPECT_FALSE(s.task->phase_condition(0, c));
  drive(g, grip, 15);
  drive(above, grip, 20);
  EXPECT_TRUE(s.task->phase_condition(0, c)) << s.task->state(c).dump();
  EXPECT_FALSE(s.task->phase_condition(1, c));
}

TEST(OpenJar, LidTurnedWithJarDownIsOpenLiftedJarIsNot) {
  Scene s("open_jar");
  Cell& c = *s.cell;
  EXPECT_FALSE(s.task->phase_condition(0, c));  // nobody touches the lid
  EXPECT_FALSE(s.task->phase_condition(1, c));
  const mjModel* m = c.model();
  double* lid = c.data()->qpos + m->jnt_qposadr[c.joint("lid_turn")];
  double* lift = c.data()->qpos + m->jnt_qposadr[c.joint("jar_lift")];
  *lid = 1.0;  // turned, but less than 90 degrees
  mj_forward(m, c.data());
  EXPECT_FALSE(s.task->phase_condition(1, c));
  *lid = 1.8;
  mj_forward(m, c.data());
  EXPECT_TRUE(s.task->phase_condition(1, c));
  *lift = 0.03;  // the jar came up with the lid: not opened the way the task asks
  mj_forward(m, c.data());
  EXPECT_FALSE(s.task->phase_condition(1, c));
  *lift = 0;
  *lid = -1.8;  // screwed the wrong way
  mj_forward(m, c.data());
  EXPECT_FALSE(s.task->phase_condition(1, c));
}

TEST(OpenJar, FingersOnTheLidHookIt) {
  Scene s("open_jar");
  Cell& c = *s.cell;
  Eigen::Vector3d lid = body_state::pos(c, c.body("lid"));
  Pose g;
  g.q = Eigen::Quaterniond(Eigen::AngleAxisd(-0.8, Eigen::Vector3d::UnitZ()) *
                           Eigen::AngleAxisd(3.14159265 / 2, Eigen::Vector3d::UnitY()));
  g.p = lid + Eigen::Vector3d(0, 0, 0.018);
  Pose above = g;
  above.p.z() += 0.10;
  auto drive = [&](const Pose& target, const std::array<double, 6>& glove, int n) {
    std::array<double, 6> h;
    for (int i = 0; i < 6; ++i) h[i] = glove_to_rad(i, glove[i]);
    for (int k = 0; k < n; ++k) {
      c.command_tcp(target);
      c.command_hand(h);
      c.step();
    }
  };
  drive(above, {0.1, 0.05, 0.05, 0.05, 0.05, 0.95}, 30);
  drive(g, {0.1, 0.05, 0.05, 0.05, 0.05, 0.95}, 25);
  drive(g, {0.95, 0.95, 0.95, 0.95, 0.95, 0.95}, 15);
  EXPECT_TRUE(s.task->phase_condition(0, c)) << s.task->state(c).dump();
}


// open_oven: the door's angle decides "open"; the fingers on the handle decide "hook".
struct Oven : Scene {
  Oven() : Scene("open_oven") {}
  double* door() { return cell->data()->qpos + cell->model()->jnt_qposadr[cell->joint("door_hinge")]; }
  // The hook pose the scripted operator uses: fingertips in the handle-door gap.
  Pose hook(double up) {
    Cell& c = *cell;
    const Eigen::Quaterniond qd = body_state::quat(c, c.body("door"));
    const Eigen::Vector3d in = qd * Eigen::Vector3d::UnitX();
    Pose g;
    g.q = Eigen::Quaterniond(Eigen::AngleAxisd(std::atan2(in.y(), in.x()), Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(3.14159265 / 2, Eigen::Vector3d::UnitY()));
    g.p = body_state::pos(c, c.body("handle")) + qd * Eigen::Vector3d(0.008, 0, up - 0.003);
    return g;
  }
  void drive(const Pose& target, const std::array<double, 6>& glove, int n, PhaseTracker* tr = nullptr) {
    std::array<double, 6> h;
    for (int i = 0; i < 6; ++i) h[i] = glove_to_rad(i, glove[i]);
    for (int k = 0; k < n; ++k) {
      cell->command_tcp(target);
      cell->command_hand(h);
      cell->step();
      if (tr) tr->update(*cell, k);
    }
  }
  // Pulls the TCP along the handle's arc about the hinge, `angle` rad in `n` ticks.
  void pull(Pose from, double angle, const std::array<double, 6>& glove, int n, PhaseTracker* tr) {
    Cell& c = *cell;
    const Eigen::Vector3d hinge = body_state::pos(c, c.body("door"));
    const Eigen::Vector3d in = body_state::quat(c, c.body("door")) * Eigen::Vector3d::UnitX();
    const Eigen::Vector3d axis(in.y(), -in.x(), 0);
    for (int k = 1; k <= n; ++k) {
      const Eigen::AngleAxisd R(angle * k / n, axis);
      Pose g;
      g.p = hinge + R * (from.p - hinge);
      g.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.6 * angle * k / n, axis)) * from.q;
      drive(g, glove, 1, tr);
    }
  }
};

const std::array<double, 6> kHookPre = {0.1, 0.5, 0.5, 0.5, 0.5, 0.1}, kHookGrip = {0.1, 0.72, 0.72, 0.72, 0.72, 0.1},
                            kFlat = {0.1, 0.05, 0.05, 0.05, 0.05, 0.1};

TEST(OpenOven, TheDoorIsOpenPastSixtyDegrees) {
  Oven s;
  Cell& c = *s.cell;
  // The handle's bar is the mesh file lib/sim/assets/oven_handle.obj (an octagonal prism).
  const int bar = c.geom("handle_bar");
  ASSERT_EQ(c.model()->geom_type[bar], mjGEOM_MESH);
  EXPECT_EQ(c.model()->mesh_vertnum[c.model()->geom_dataid[bar]], 16);
  EXPECT_FALSE(s.task->phase_condition(0, c));  // nobody touches the handle
  EXPECT_FALSE(s.task->phase_condition(1, c));
  *s.door() = 0.9;  // 52 degrees
  mj_forward(c.model(), c.data());
  EXPECT_FALSE(s.task->phase_condition(1, c));
  *s.door() = 1.1;
  mj_forward(c.model(), c.data());
  EXPECT_TRUE(s.task->phase_condition(1, c));
  // The spring (stronger than the door's weight) brings a door that is let go back up (until the
  // hinge's friction holds it): it does not stay open by itself.
  c.step_physics(1000);
  EXPECT_LT(*s.door(), 0.5);
}

TEST(OpenOven, HookedFingersPullItOpenFlatFingersDoNot) {
  {
    Oven s;
    PhaseTracker tr(*s.task);
    Pose h = s.hook(0);
    s.drive(s.hook(0.08), kHookPre, 30, &tr);
    s.drive(h, kHookPre, 25, &tr);
    s.drive(h, kHookGrip, 10, &tr);
    EXPECT_EQ(tr.reached(), 1) << s.task->state(*s.cell).dump();
    s.pull(h, 1.3, kHookGrip, 40, &tr);
    EXPECT_TRUE(tr.all_reached()) << s.task->state(*s.cell).dump();
  }
  {
    // The wrong operator: the same motion with the fingers flat never hooks the handle (the
    // straight fingers reach over the door's top edge instead); "hook" fails, and so "open" cannot
    // count, however far the door comes down: phases come in order.
    Oven s;
    PhaseTracker tr(*s.task);
    Pose h = s.hook(0);
    s.drive(s.hook(0.08), kFlat, 30, &tr);
    s.drive(h, kFlat, 25, &tr);
    s.pull(h, 1.3, kFlat, 40, &tr);
    EXPECT_EQ(tr.reached(), 0) << s.task->state(*s.cell).dump();
  }
}

// pour: "pour" counts the grains inside the bowl; "grasp" needs the cup held off its stand.
TEST(Pour, GrainsInTheBowlArePouredTheCupOnItsStandIsNotGrasped) {
  Scene s("pour");
  Cell& c = *s.cell;
  c.step_physics(200);  // the grains settle in the cup
  EXPECT_FALSE(s.task->phase_condition(0, c));
  EXPECT_FALSE(s.task->phase_condition(1, c));
  EXPECT_EQ(s.task->state(c)["grains_in_bowl"], 0);
  const Eigen::Vector3d bowl = body_state::pos(c, c.body("bowl"));
  const int n = s.task->state(c)["grains"];
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = bowl + Eigen::Vector3d(0.02 * (i % 3) - 0.02, 0.02 * (i / 3 % 3) - 0.02, 0.02 + 0.015 * (i / 9));
    if (i < 6) s.place_free(fmt::format("grain{}_free", i), p, 0.0);
  }
  c.step_physics(300);
  EXPECT_EQ(s.task->state(c)["grains_in_bowl"], 6);
  EXPECT_FALSE(s.task->phase_condition(1, c)) << "6 of 10 is short of 70%";
  s.place_free("grain6_free", bowl + Eigen::Vector3d(0, 0, 0.04), 0.5);
  EXPECT_TRUE(s.task->phase_condition(1, c)) << s.task->state(c).dump();
  EXPECT_FALSE(s.task->phase_condition(0, c));  // the cup was never lifted
}
// toast_bread (a built-in task file): a slice standing in the slot, let go of, is inserted; lying
// across the walls it is not; the lever counts as pressed once pushed 18 mm of its 30 mm down, and
// its spring lifts it back.
TEST(ToastBread, SliceInTheSlotIsInsertedTheLeverPressed) {
  Scene s("toast_bread");
  Cell& c = *s.cell;
  for (int i = 0; i < 3; ++i) EXPECT_FALSE(s.task->phase_condition(i, c));
  const Eigen::Vector3d toaster = body_state::pos(c, c.body("toaster"));
  s.place_free("slice_free", toaster + Eigen::Vector3d(0, 0, 0.045), 1.0);  // into the slot
  EXPECT_TRUE(s.task->phase_condition(1, c));
  EXPECT_FALSE(s.task->phase_condition(0, c));  // nobody holds it
  // Lying across the slot's walls (turned on its face, on top of them): not inserted.
  {
    const mjModel* m = c.model();
    double* q = c.data()->qpos + m->jnt_qposadr[c.joint("slice_free")];
    const Eigen::Quaterniond flat(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitY()));
    q[0] = toaster.x() + 0.033, q[1] = toaster.y(), q[2] = 0.07;
    q[3] = flat.w(), q[4] = flat.x(), q[5] = flat.y(), q[6] = flat.z();
    mj_forward(m, c.data());
    c.step_physics(500);
    EXPECT_FALSE(s.task->phase_condition(1, c));
  }
  const int lever = c.model()->jnt_qposadr[c.joint("lever_slide")];
  EXPECT_FALSE(s.task->phase_condition(2, c));
  c.data()->qpos[lever] = -0.012;
  mj_forward(c.model(), c.data());
  EXPECT_FALSE(s.task->phase_condition(2, c));
  c.data()->qpos[lever] = -0.025;
  mj_forward(c.model(), c.data());
  EXPECT_TRUE(s.task->phase_condition(2, c));
  c.step_physics(500);  // let go of: the spring brings it back up
  EXPECT_FALSE(s.task->phase_condition(2, c));
  EXPECT_GT(c.data()->qpos[lever], -0.005);
}

}  // namespace
}  // namespace dq::sim
