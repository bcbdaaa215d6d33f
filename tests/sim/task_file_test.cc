// Tasks from YAML files (sim/task_file.h): the built-in pick_place is its task file; a task a lab
// writes — a mesh object of its own (written here as OBJ) and a tray — is demonstrated by the
// scripted pick-and-place operator through the same EpisodeRunner as dq collect; an articulated
// part's joint condition reads the hinge; bad files are refused with the key named.
#include "sim/task_file.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <numbers>

#include "core/config.h"
#include "core/error.h"
#include "sim/episode_runner.h"
#include "tests/testing/testing.h"

namespace dq::sim {
namespace {

void write(const std::filesystem::path& p, const std::string& text) { std::ofstream(p) << text; }

// A closed box [0, w] x [0, d] x [0, h] in millimetres as OBJ (quads, counter-clockwise outside).
void write_box_obj(const std::filesystem::path& p, double w, double d, double h) {
  std::ofstream f(p);
  const double c[8][3] = {{0, 0, 0}, {w, 0, 0}, {w, d, 0}, {0, d, 0}, {0, 0, h}, {w, 0, h}, {w, d, h}, {0, d, h}};
  for (const auto& v : c) f << "v " << v[0] << " " << v[1] << " " << v[2] << "\n";
  f << "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 3 4 8 7\nf 1 5 8 4\nf 2 3 7 6\n";
}

TEST(TaskFile, BuiltInPickPlaceIsItsTaskFile) {
  auto builtin = make_task("pick_place");
  EXPECT_EQ(builtin->phases(), (std::vector<std::string>{"grasp", "place"}));
  EXPECT_EQ(builtin->script().name, "pick_place");
  EXPECT_EQ(builtin->script().roles.at("object"), "toy");
  auto file = load_task_file(testing::source_path("lib/sim/assets/pick_place.yaml").string());
  for (uint64_t seed = 0; seed < 5; ++seed) {
    Rng a(seed, 1), b(seed, 1);
    EXPECT_EQ(builtin->build(a).worldbody, file->build(b).worldbody);
    EXPECT_EQ(builtin->layout(), file->layout());
  }
}

const char* kMugTask = R"(name: mug_to_tray
description: put a mug of the lab's own into a tray
time_limit: 30
objects:
  - name: mug
    mesh: {file: meshes/mug.obj, scale: 0.001, collision: box}
    color: {choose: [red, blue]}
    xy: [[0.44, 0.52], [-0.18, -0.06]]
    mass: 0.05
    friction: [1.0, 0.02, 0.004]
    condim: 6
  - name: tray
    open_box: {inner_half_width: 0.08, wall_height: 0.05}
    xy: [[0.46, 0.54], [0.17, 0.23]]
    rgba: [0.3, 0.6, 0.3, 1]
phases:
  - name: grasp
    all:
      - contact: {object: mug, min: 2}
      - lifted: {object: mug, height: 0.03}
  - name: place
    all:
      - inside: {object: mug, region: tray}
      - contact: {object: mug, max: 0}
      - at_rest: {object: mug}
operator: {script: pick_place, object: mug, container: tray}
)";

TEST(TaskFile, ALabsMeshTaskIsDemonstratedWithoutCxx) {
  testing::TempDir dir("taskfile");
  std::filesystem::create_directories(dir / "meshes");
  write_box_obj(dir / "meshes/mug.obj", 36, 36, 44);
  write(dir / "mug.yaml", kMugTask);
  const std::string path = (dir / "mug.yaml").string();
  auto task = make_task(path);  // what dq collect/eval --task FILE.yaml do
  EXPECT_EQ(task->name(), "mug_to_tray");
  Rng rng(0, 1);
  SceneSpec s = task->build(rng);
  EXPECT_NE(s.assets.find("<mesh name=\"mug_mesh\""), std::string::npos);
  // Drawn as the mesh, colliding as its bounding box (MuJoCo 2.2 collides a convex hull through one
  // contact point per pair: the same operator moved it 3/20 times with collision: hull, 20/20 so).
  EXPECT_NE(s.worldbody.find("type=\"mesh\" mesh=\"mug_mesh\" material=\"mug\" contype=\"0\""), std::string::npos);
  EXPECT_NE(s.worldbody.find("<geom name=\"mug_geom\" type=\"box\" size=\"0.0180 0.0180 0.0220\""), std::string::npos);
  const auto layout = task->layout();
  EXPECT_EQ(layout["mug"]["shape"], "mesh");
  EXPECT_NEAR(layout["mug"]["size"][2].get<double>(), 0.022, 1e-9);  // half height, metres

  int ok = 0;
  for (uint64_t seed = 0; seed < 3; ++seed) {
    EpisodeConfig cfg;
    cfg.task = path;
    cfg.seed = seed;
    cfg.render = false;
    EpisodeRunner r(cfg);
    // The mesh sits centred, on the table, before the operator starts.
    const Eigen::Vector3d p = body_state::pos(r.cell(), r.cell().body("mug"));
    EXPECT_NEAR(p.z(), 0.022, 0.003);
    auto res = r.run([](const episode::Frame&, const std::vector<episode::CameraFrame>&) {});
    ok += res.success;
    if (res.success) {
      EXPECT_LT(res.phases[0].frame, res.phases[1].frame);
    }
  }
  EXPECT_EQ(ok, 3) << "the scripted operator should move the lab's mug into the tray";
}

TEST(TaskFile, AnArticulatedPartsJointCondition) {
  testing::TempDir dir("taskfile");
  write(dir / "door.yaml", R"(name: swing_door
objects:
  - name: cabinet
    shape: box
    size: [0.08, 0.08, 0.06]
    xy: [0.5, 0.0]
    joint: fixed
    parts:
      - name: door
        shape: box
        size: [0.005, 0.07, 0.05]
        pos: [-0.09, 0, 0]
        joint: {type: hinge, name: door_hinge, axis: [0, 0, 1], pos: [0, -0.07, 0], range: [0, 100], stiffness: 0.2, damping: 0.03}
        mass: 0.1
phases:
  - name: open
    all:
      - joint: {name: door_hinge, above: 30}
)");
  auto task = make_task((dir / "door.yaml").string());
  EXPECT_EQ(task->script().name, "");  // no operator: policies and a real rig only
  Rng rng(1, 1);
  SceneSpec s = task->build(rng);
  CellOptions o;
  o.cameras.clear();
  Cell cell(s, o);
  task->bind(cell);
  cell.reset(arm_home(), {}, 0.1);
  const int adr = cell.model()->jnt_qposadr[cell.joint("door_hinge")];
  EXPECT_NEAR(cell.model()->jnt_range[2 * cell.joint("door_hinge") + 1], 100 * std::numbers::pi / 180, 1e-6);
  cell.data()->qpos[adr] = 0.4;  // 23 degrees
  mj_forward(cell.model(), cell.data());
  EXPECT_FALSE(task->phase_condition(0, cell));
  cell.data()->qpos[adr] = 0.6;  // 34 degrees
  mj_forward(cell.model(), cell.data());
  EXPECT_TRUE(task->phase_condition(0, cell));
  EXPECT_NEAR(task->state(cell)["door_hinge"].get<double>(), 0.6, 1e-12);
  // The spring closes it again.
  cell.step_physics(1500);
  EXPECT_FALSE(task->phase_condition(0, cell));
}

// A deliberately wrong operator fails the right phase: toast_bread's own file with the operator's
// toaster bound to the rack — the slice is taken out of the rack (grasp) and put back into it, so
// it is never inserted into the toaster, and the lever is never reached in order.
TEST(TaskFile, ToastBreadWithTheToasterMistakenFailsInsert) {
  std::ifstream in(testing::source_path("lib/sim/assets/toast_bread.yaml"));
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string right = "toaster: toaster, lever: lever}";
  const size_t at = text.find(right);
  ASSERT_NE(at, std::string::npos);
  text.replace(at, right.size(), "toaster: rack, lever: lever}");
  testing::TempDir dir("taskfile");
  write(dir / "wrong.yaml", text);
  EpisodeConfig cfg;
  cfg.task = (dir / "wrong.yaml").string();
  cfg.seed = 0;
  cfg.render = false;
  EpisodeRunner r(cfg);
  auto res = r.run([](const episode::Frame&, const std::vector<episode::CameraFrame>&) {});
  EXPECT_FALSE(res.success);
  ASSERT_EQ(res.phases.size(), 3u);
  EXPECT_TRUE(res.phases[0].success) << "the slice is still taken out of the rack";
  EXPECT_FALSE(res.phases[1].success) << "it was never put into the toaster";
  EXPECT_FALSE(res.phases[2].success);
}

// Each broken file is refused with the file and the key in the message.
TEST(TaskFile, BadFilesNameTheKey) {
  testing::TempDir dir("taskfile");
  const std::string good_object = "  - name: toy\n    shape: box\n    size: [0.02, 0.02, 0.02]\n    xy: [0.5, 0]\n";
  const std::string good_phases = "phases:\n  - name: grasp\n    all:\n      - contact: {object: toy, min: 2}\n";
  struct Case {
    std::string text, key;
  } cases[] = {
      {"name: t\nobjects:\n" + good_object + good_phases + "phasess: []\n", "phasess: unknown key"},
      {"name: t\nobjects:\n" + good_object + "    sizee: 1\n" + good_phases, "objects[0].sizee: unknown key"},
      {"name: t\nobjects:\n  - name: toy\n    shape: box\n    size: [-0.02, 0.02, 0.02]\n    xy: [0.5, 0]\n" + good_phases,
       "objects[0].size[0]"},
      {"name: t\nobjects:\n  - name: toy\n    shape: box\n    size: [0.02, 0.02]\n    xy: [0.5, 0]\n" + good_phases,
       "objects[0].size: a box takes 3"},
      {"name: t\nobjects:\n  - name: toy\n    shape: cone\n    size: [0.02]\n    xy: [0.5, 0]\n" + good_phases, "objects[0].shape: 'cone'"},
      {"name: t\nobjects:\n" + good_object + "    color: mauve\n" + good_phases, "objects[0].color: unknown colour 'mauve'"},
      {"name: t\nobjects:\n" + good_object + "    xy: [[0.6, 0.5], 0]\n" + good_phases, "objects[0].xy[0]: range [0.6, 0.5] is empty"},
      {"name: t\nobjects:\n" + good_object + "phases:\n  - name: grasp\n    all:\n      - contact: {object: mug, min: 2}\n",
       "phases[0].all[0].contact.object: no object 'mug'"},
      {"name: t\nobjects:\n" + good_object + "phases:\n  - name: grasp\n    all:\n      - touching: {object: toy}\n",
       "phases[0].all[0].touching: unknown condition"},
      {"name: t\nobjects:\n" + good_object + "phases:\n  - name: open\n    all:\n      - joint: {name: lid, above: 30}\n",
       "phases[0].all[0].joint.name: no hinge or slide joint 'lid'"},
      {"name: t\nobjects:\n" + good_object + good_phases + "operator: {script: juggle}\n", "operator.script: 'juggle'"},
      {"name: t\nobjects:\n" + good_object + good_phases + "operator: {script: pick_place, object: toy, container: toy}\n",
       "operator.container: 'toy' is not an open box"},
      {"name: t\nobjects:\n  - name: toy\n    mesh: missing.stl\n    xy: [0.5, 0]\n" + good_phases, "missing.stl"},
      {"name: t\nobjects:\n" + good_object + "    joint: {type: ball}\n" + good_phases, "objects[0].joint.type: 'ball'"},
      {"name: t\nobjects:\n  - name: toy\n    mesh: {file: m.obj, collision: sphere}\n    xy: [0.5, 0]\n" + good_phases,
       "objects[0].mesh.collision: 'sphere'"},
      // Names reach the MJCF: a joint name that closes its attribute and adds an <include>, an
      // object or task name outside the safe identifier set.
      {"name: t\nobjects:\n" + good_object +
           "    joint: {type: hinge, name: 'lid\"/><include file=\"/etc/passwd\"/><joint name=\"x'}\n" + good_phases,
       "objects[0].joint.name: 'lid\"/><include"},
      {"name: t\nobjects:\n  - name: \"toy'\"\n    shape: box\n    size: [0.02, 0.02, 0.02]\n    xy: [0.5, 0]\n" + good_phases,
       "objects[0].name: 'toy''"},
      {"name: '<t>'\nobjects:\n" + good_object + good_phases, "name: '<t>' cannot name a task"},
  };
  for (const auto& c : cases) {
    write(dir / "bad.yaml", c.text);
    try {
      load_task_file((dir / "bad.yaml").string());
      ADD_FAILURE() << "accepted:\n" << c.text;
    } catch (const Error& e) {
      EXPECT_NE(e.message().find("bad.yaml"), std::string::npos) << e.message();
      EXPECT_NE(e.message().find(c.key), std::string::npos) << "expected '" << c.key << "' in: " << e.message();
    }
  }
  // A broken mesh names the mesh file; a missing task file names itself.
  write(dir / "broken.obj", "v 0 0 0\nf 1 2 3\n");
  write(dir / "bad.yaml", "name: t\nobjects:\n  - name: toy\n    mesh: broken.obj\n    xy: [0.5, 0]\n" + good_phases);
  try {
    load_task_file((dir / "bad.yaml").string());
    ADD_FAILURE() << "a broken mesh was accepted";
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("broken.obj"), std::string::npos) << e.message();
    EXPECT_NE(e.message().find("objects[0].mesh"), std::string::npos) << e.message();
  }
  EXPECT_THROW(make_task((dir / "none.yaml").string()), Error);
}

}  // namespace
}  // namespace dq::sim
