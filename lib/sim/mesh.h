// dq/sim: task objects from mesh files. Any format assimp reads (OBJ, STL, PLY, glTF, ...) becomes a
// MuJoCo mesh asset, written into the scene's XML (vertices and faces inline: the scene needs no
// file of its own at run time).
//
//   MeshOptions o;  o.scale = 0.001;                    // a file in millimetres
//   Mesh m = load_mesh("objects/mug.stl", o);           // all of the file's meshes, in metres
//   std::string asset = mjcf_mesh_asset("mug", m);      // <mesh name="mug" vertex=".." face=".."/>
//
// Collision: MuJoCo collides a mesh geom through its convex hull, so one mesh is the convex-hull
// approximation; a non-convex object is given as a set of convex parts (one file each, or one file
// whose separate meshes are the parts: load_mesh_parts), one geom per part in the same body. Mass:
// the geoms get a density (kg/m³) and MuJoCo integrates each mesh's volume and inertia (closed,
// consistently oriented surfaces; the loader reports an open one).
//
// Errors (dq::Error naming the file): a missing or unreadable file, a file assimp cannot parse, a
// file without triangles, a degenerate (flat or empty) mesh.
#pragma once
#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace dq::sim {

struct MeshOptions {
  double scale = 1.0;  // metres per file unit (0.001 for millimetres)
};

struct Mesh {
  std::string source;                     // the file
  std::vector<Eigen::Vector3d> vertices;  // metres; identical vertices joined
  std::vector<std::array<int, 3>> faces;  // triangles, counter-clockwise seen from outside
  bool closed = false;                    // every edge shared by exactly two triangles

  double volume() const;                  // signed volume (divergence theorem); > 0 when outward
  Eigen::Vector3d min() const, max() const;  // axis-aligned bounds
};

// Every mesh of the file merged into one (node transforms applied, polygons triangulated).
Mesh load_mesh(const std::string& path, const MeshOptions& opt = {});
// The file's meshes kept apart: one convex part each (a decomposition saved as one file).
std::vector<Mesh> load_mesh_parts(const std::string& path, const MeshOptions& opt = {});

// A mesh held in memory (a file's bytes: a mesh shipped inside the program), read by assimp as
// the given format ("obj", "stl", "ply", ...); `name` stands for the file in errors.
Mesh load_mesh_from_memory(const std::string& data, const std::string& format, const std::string& name,
                           const MeshOptions& opt = {});

// <mesh name="NAME" vertex="x y z ..." face="a b c ..."/> for the scene's <asset> section.
std::string mjcf_mesh_asset(const std::string& name, const Mesh& m);
// A geom of that mesh (for a body of the scene's <worldbody>): type mesh, the density, rgba.
std::string mjcf_mesh_geom(const std::string& geom_name, const std::string& mesh_name, double density,
                           const std::array<double, 4>& rgba = {0.8, 0.8, 0.8, 1});

}  // namespace dq::sim
