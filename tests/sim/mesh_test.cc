// Objects from mesh files (sim/mesh.h): a box written by the test as OBJ (quads, millimetres) and as
// ASCII STL gives the same geometry, the same MuJoCo mesh volume and the mass density × volume;
// parts stay apart; a missing, broken or flat file is an error naming it.
#include "sim/mesh.h"

#include <gtest/gtest.h>

#include <array>
#include <fstream>
#include <set>
#include <vector>

#include <mujoco/mujoco.h>

#include "core/error.h"
#include "core/fs.h"
#include "tests/testing/testing.h"

namespace dq::sim {
namespace {

// A box [0, 50] x [0, 30] x [0, 20] mm: 8 corners, 6 quads ordered counter-clockwise from outside.
const std::array<Eigen::Vector3d, 8> kCorners = {{{0, 0, 0},  {50, 0, 0},  {50, 30, 0},  {0, 30, 0},
                                                  {0, 0, 20}, {50, 0, 20}, {50, 30, 20}, {0, 30, 20}}};
std::vector<std::array<int, 4>> box_quads() {
  std::vector<std::array<int, 4>> q = {{0, 1, 2, 3}, {4, 5, 6, 7}, {0, 1, 5, 4}, {3, 2, 6, 7}, {0, 3, 7, 4}, {1, 2, 6, 5}};
  const Eigen::Vector3d centre(25, 15, 10);
  for (auto& f : q) {
    const Eigen::Vector3d n = (kCorners[f[1]] - kCorners[f[0]]).cross(kCorners[f[2]] - kCorners[f[0]]);
    const Eigen::Vector3d c = (kCorners[f[0]] + kCorners[f[2]]) / 2 - centre;
    if (n.dot(c) < 0) std::swap(f[1], f[3]);  // make it counter-clockwise seen from outside
  }
  return q;
}

void write_obj(const std::string& path, const Eigen::Vector3d& offset = Eigen::Vector3d::Zero(), const char* object = nullptr,
               int base = 0) {
  std::ofstream f(path, base ? std::ios::app : std::ios::trunc);
  if (object) f << "o " << object << "\n";
  for (const auto& c : kCorners) f << "v " << c.x() + offset.x() << " " << c.y() + offset.y() << " " << c.z() + offset.z() << "\n";
  for (const auto& q : box_quads())
    f << "f " << base + q[0] + 1 << " " << base + q[1] + 1 << " " << base + q[2] + 1 << " " << base + q[3] + 1 << "\n";
}

void write_stl(const std::string& path) {
  std::ofstream f(path);
  f << "solid box\n";
  for (const auto& q : box_quads())
    for (const auto& t : {std::array<int, 3>{q[0], q[1], q[2]}, std::array<int, 3>{q[0], q[2], q[3]}}) {
      Eigen::Vector3d n = (kCorners[t[1]] - kCorners[t[0]]).cross(kCorners[t[2]] - kCorners[t[0]]).normalized();
      f << "  facet normal " << n.x() << " " << n.y() << " " << n.z() << "\n    outer loop\n";
      for (int k : t) f << "      vertex " << kCorners[k].x() << " " << kCorners[k].y() << " " << kCorners[k].z() << "\n";
      f << "    endloop\n  endfacet\n";
    }
  f << "endsolid box\n";
}

// Compiles a scene with the mesh in a free body of the given density; returns (mass, mesh volume).
std::pair<double, double> mujoco_mass(const Mesh& m, double density, const std::string& dir) {
  const std::string xml = "<mujoco>\n  <asset>\n" + mjcf_mesh_asset("obj", m) + "  </asset>\n  <worldbody>\n" +
                          "    <body name=\"b\">\n      <freejoint/>\n" + mjcf_mesh_geom("g", "obj", density) +
                          "    </body>\n  </worldbody>\n</mujoco>\n";
  const std::string path = dir + "/scene.xml";
  fs::atomic_write(path, xml);
  char err[1000] = "";
  mjModel* model = mj_loadXML(path.c_str(), nullptr, err, sizeof(err));
  EXPECT_NE(model, nullptr) << err;
  if (!model) return {0, 0};
  const int b = mj_name2id(model, mjOBJ_BODY, "b");
  const double mass = model->body_mass[b];
  // MuJoCo's own volume: mass / density of the single geom.
  mj_deleteModel(model);
  return {mass, mass / density};
}

TEST(Mesh, ObjAndStlOfTheSameBoxGiveTheSameGeometryAndMass) {
  testing::TempDir tmp("mesh");
  const std::string obj = (tmp / "box.obj").string(), stl = (tmp / "box.stl").string();
  write_obj(obj);
  write_stl(stl);
  MeshOptions mm;
  mm.scale = 0.001;
  const Mesh a = load_mesh(obj, mm), b = load_mesh(stl, mm);
  for (const Mesh* m : {&a, &b}) {
    EXPECT_EQ(m->vertices.size(), 8u) << m->source;
    EXPECT_EQ(m->faces.size(), 12u) << m->source;
    EXPECT_TRUE(m->closed) << m->source;
    EXPECT_NEAR(m->volume(), 0.05 * 0.03 * 0.02, 1e-12) << m->source;  // outward, in cubic metres
    EXPECT_TRUE(m->min().isApprox(Eigen::Vector3d(0, 0, 0), 1e-12)) << m->source;
    EXPECT_TRUE((m->max() - Eigen::Vector3d(0.05, 0.03, 0.02)).norm() < 1e-12) << m->source;
  }
  std::set<std::array<long, 3>> va, vb;
  for (const auto& v : a.vertices) va.insert({std::lround(v.x() * 1e6), std::lround(v.y() * 1e6), std::lround(v.z() * 1e6)});
  for (const auto& v : b.vertices) vb.insert({std::lround(v.x() * 1e6), std::lround(v.y() * 1e6), std::lround(v.z() * 1e6)});
  EXPECT_EQ(va, vb);
  // MuJoCo integrates the same mass from either: density 800 kg/m³ x 3e-5 m³ = 24 g.
  const auto [ma, vola] = mujoco_mass(a, 800, tmp.path().string());
  const auto [mb, volb] = mujoco_mass(b, 800, tmp.path().string());
  EXPECT_NEAR(ma, 0.024, 1e-6);  // MuJoCo keeps mesh vertices in float
  EXPECT_NEAR(mb, 0.024, 1e-6);
  EXPECT_NEAR(vola, volb, 1e-15);
}

TEST(Mesh, PartsOfOneFileStayApart) {
  testing::TempDir tmp("mesh");
  const std::string obj = (tmp / "two.obj").string();
  write_obj(obj, Eigen::Vector3d::Zero(), "left");
  write_obj(obj, Eigen::Vector3d(100, 0, 0), "right", 8);
  MeshOptions mm;
  mm.scale = 0.001;
  const auto parts = load_mesh_parts(obj, mm);
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_EQ(parts[0].vertices.size(), 8u);
  EXPECT_NEAR(parts[1].min().x(), 0.1, 1e-12);
  const Mesh all = load_mesh(obj, mm);
  EXPECT_EQ(all.vertices.size(), 16u);
  EXPECT_NEAR(all.volume(), 2 * 3e-5, 1e-12);
}

// A mesh shipped inside the program (a built-in task's object) reads as the same file would.
TEST(Mesh, BytesInMemoryReadAsTheirFile) {
  testing::TempDir tmp("mesh");
  const std::string obj = (tmp / "box.obj").string();
  write_obj(obj);
  MeshOptions mm;
  mm.scale = 0.001;
  const Mesh a = load_mesh(obj, mm);
  const Mesh b = load_mesh_from_memory(fs::read_file(obj), "obj", "box.obj", mm);
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  for (size_t i = 0; i < a.vertices.size(); ++i) EXPECT_EQ(a.vertices[i], b.vertices[i]);
  EXPECT_EQ(a.faces, b.faces);
  EXPECT_TRUE(b.closed);
  EXPECT_NEAR(b.volume(), 3e-5, 1e-12);
  try {
    load_mesh_from_memory("v 1 2\nf 1 2 3 4 5\n", "obj", "handle.obj", mm);
    FAIL() << "a broken mesh was read";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "handle.obj");
  }
}

TEST(Mesh, BadFilesAreErrorsNamingTheFile) {
  testing::TempDir tmp("mesh");
  auto where = [](const std::string& path, const MeshOptions& o = {}) -> std::string {
    try {
      load_mesh(path, o);
    } catch (const Error& e) {
      EXPECT_EQ(e.where(), path);
      return e.what();
    }
    return "no error";
  };
  EXPECT_NE(where((tmp / "none.obj").string()).find("no such mesh file"), std::string::npos);
  const std::string bad = (tmp / "bad.stl").string();
  fs::atomic_write(bad, "solid x\n  facet normal 0 0 1\n    outer loop\n      vertex 1 2\nendsolid\n");
  EXPECT_NE(where(bad).find("cannot read the mesh"), std::string::npos) << where(bad);
  const std::string flat = (tmp / "flat.obj").string();
  fs::atomic_write(flat, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_NE(where(flat).find("flat"), std::string::npos) << where(flat);
  const std::string box = (tmp / "box.obj").string();
  write_obj(box);
  MeshOptions zero;
  zero.scale = 0;
  EXPECT_NE(where(box, zero).find("scale"), std::string::npos);
  // Malformed PLY files — faces that index past the vertex list, a face claiming 200 corners, a
  // vertex count larger than the file — are errors naming the file, never a crash or a garbage mesh.
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                           "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
                           "0 0 0\n1 0 0\n0 1 0\n0 0 1\n";
  for (const std::string faces : {"3 0 1 2\n3 0 1 99999\n", "3 0 1 2\n3 -5 1 2\n", "3 0 1 2\n200 0 1 2\n"}) {
    const std::string ply = (tmp / "bad.ply").string();
    fs::atomic_write(ply, head + faces);
    EXPECT_NE(where(ply), "no error") << faces;
  }
  const std::string many = (tmp / "many.ply").string();
  fs::atomic_write(many, "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\n"
                         "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n" +
                             std::string(40, '\0'));
  EXPECT_NE(where(many), "no error");
}

}  // namespace
}  // namespace dq::sim
