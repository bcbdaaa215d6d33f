// Mesh files through assimp (the only translation unit that includes it).
#include "sim/mesh.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <tuple>

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <fmt/format.h>

#include "core/error.h"

namespace dq::sim {

namespace {

using Key = std::tuple<double, double, double>;

// Appends one assimp mesh (transformed by T) to out, joining vertices equal to 1e-9 m.
void append(const aiMesh& am, const aiMatrix4x4& T, double scale, Mesh& out, std::map<Key, int>& index) {
  std::vector<int> remap(am.mNumVertices);
  for (unsigned i = 0; i < am.mNumVertices; ++i) {
    const aiVector3D p = T * am.mVertices[i];
    const Eigen::Vector3d v(scale * p.x, scale * p.y, scale * p.z);
    const Key k{std::round(v.x() * 1e9), std::round(v.y() * 1e9), std::round(v.z() * 1e9)};
    auto it = index.find(k);
    if (it == index.end()) {
      it = index.emplace(k, static_cast<int>(out.vertices.size())).first;
      out.vertices.push_back(v);
    }
    remap[i] = it->second;
  }
  for (unsigned f = 0; f < am.mNumFaces; ++f) {
    const aiFace& face = am.mFaces[f];
    if (face.mNumIndices != 3) continue;  // points and lines (aiProcess_SortByPType leaves them apart)
    std::array<int, 3> t{remap[face.mIndices[0]], remap[face.mIndices[1]], remap[face.mIndices[2]]};
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;  // collapsed by the join
    out.faces.push_back(t);
  }
}

// What append() relies on, checked here too (assimp's own validation runs first, kFlags): vertices
// present and finite, every face index inside the vertex list.
void check_mesh(const aiMesh& am, const std::string& path) {
  if (am.mNumVertices > 0 && !am.mVertices) throw Error(path, "malformed mesh: vertices missing");
  if (am.mNumFaces > 0 && !am.mFaces) throw Error(path, "malformed mesh: faces missing");
  for (unsigned i = 0; i < am.mNumVertices; ++i)
    if (!std::isfinite(am.mVertices[i].x) || !std::isfinite(am.mVertices[i].y) || !std::isfinite(am.mVertices[i].z))
      throw Error(path, fmt::format("malformed mesh: vertex {} is not finite", i));
  for (unsigned f = 0; f < am.mNumFaces; ++f) {
    const aiFace& face = am.mFaces[f];
    if (face.mNumIndices > 0 && !face.mIndices) throw Error(path, fmt::format("malformed mesh: face {} has no indices", f));
    for (unsigned k = 0; k < face.mNumIndices; ++k)
      if (face.mIndices[k] >= am.mNumVertices)
        throw Error(path, fmt::format("malformed mesh: face {} uses vertex {} of {}", f, face.mIndices[k], am.mNumVertices));
  }
}

void walk(const aiScene& s, const aiNode& n, const aiMatrix4x4& parent, double scale, bool split, std::vector<Mesh>& parts,
          std::map<Key, int>& shared_index, const std::string& path, int depth = 0) {
  if (depth > 64) throw Error(path, "malformed mesh: its node tree is deeper than 64 levels");
  const aiMatrix4x4 T = parent * n.mTransformation;
  for (unsigned k = 0; k < n.mNumMeshes; ++k) {
    if (n.mMeshes[k] >= s.mNumMeshes || !s.mMeshes[n.mMeshes[k]])
      throw Error(path, fmt::format("malformed mesh: a node refers to mesh {} of {}", n.mMeshes[k], s.mNumMeshes));
    const aiMesh& am = *s.mMeshes[n.mMeshes[k]];
    check_mesh(am, path);
    if (split) {
      parts.push_back(Mesh{path, {}, {}, false});
      std::map<Key, int> idx;
      append(am, T, scale, parts.back(), idx);
    } else {
      append(am, T, scale, parts[0], shared_index);
    }
  }
  for (unsigned c = 0; c < n.mNumChildren; ++c)
    if (n.mChildren[c]) walk(s, *n.mChildren[c], T, scale, split, parts, shared_index, path, depth + 1);
}

void finish(Mesh& m, const std::string& path) {
  if (m.faces.empty()) throw Error(path, "the mesh has no triangles");
  const Eigen::Vector3d ext = m.max() - m.min();
  if (!(ext.minCoeff() > 1e-6))
    throw Error(path, fmt::format("the mesh is flat or empty (extent {:.3g} x {:.3g} x {:.3g} m; wrong scale?)", ext.x(),
                                  ext.y(), ext.z()));
  std::map<std::pair<int, int>, int> edges;
  for (const auto& f : m.faces)
    for (int e = 0; e < 3; ++e) {
      int a = f[e], b = f[(e + 1) % 3];
      ++edges[{std::min(a, b), std::max(a, b)}];
    }
  m.closed = std::all_of(edges.begin(), edges.end(), [](const auto& kv) { return kv.second == 2; });
}

// ValidateDataStructure first: assimp checks what its importer produced (indices in range, arrays
// present) before any other step uses it — a malformed PLY crashed inside assimp without it.
constexpr unsigned kFlags =
    aiProcess_ValidateDataStructure | aiProcess_Triangulate | aiProcess_JoinIdenticalVertices | aiProcess_SortByPType;

// The scene assimp read (from a file or from memory) as meshes; `path` names it in errors.
std::vector<Mesh> convert(const Assimp::Importer& imp, const aiScene* s, const std::string& path, const MeshOptions& opt,
                          bool split) {
  if (!s || !s->mRootNode || (s->mFlags & AI_SCENE_FLAGS_INCOMPLETE))
    throw Error(path, std::string("cannot read the mesh: ") + imp.GetErrorString());
  if (s->mNumMeshes == 0) throw Error(path, "the file holds no mesh");
  std::vector<Mesh> parts;
  if (!split) parts.push_back(Mesh{path, {}, {}, false});
  std::map<Key, int> index;
  walk(*s, *s->mRootNode, aiMatrix4x4(), opt.scale, split, parts, index, path);
  for (auto& m : parts) finish(m, path);
  return parts;
}

std::vector<Mesh> load(const std::string& path, const MeshOptions& opt, bool split) {
  if (!std::filesystem::exists(path)) throw Error(path, "no such mesh file");
  if (!(opt.scale > 0)) throw Error(path, fmt::format("mesh scale {} must be > 0", opt.scale));
  Assimp::Importer imp;
  return convert(imp, imp.ReadFile(path, kFlags), path, opt, split);
}

}  // namespace

double Mesh::volume() const {
  double v = 0;
  for (const auto& f : faces) v += vertices[f[0]].dot(vertices[f[1]].cross(vertices[f[2]]));
  return v / 6.0;
}
Eigen::Vector3d Mesh::min() const {
  Eigen::Vector3d m = Eigen::Vector3d::Constant(1e300);
  for (const auto& v : vertices) m = m.cwiseMin(v);
  return m;
}
Eigen::Vector3d Mesh::max() const {
  Eigen::Vector3d m = Eigen::Vector3d::Constant(-1e300);
  for (const auto& v : vertices) m = m.cwiseMax(v);
  return m;
}

Mesh load_mesh(const std::string& path, const MeshOptions& opt) { return std::move(load(path, opt, false)[0]); }
std::vector<Mesh> load_mesh_parts(const std::string& path, const MeshOptions& opt) { return load(path, opt, true); }

Mesh load_mesh_from_memory(const std::string& data, const std::string& format, const std::string& name,
                           const MeshOptions& opt) {
  if (!(opt.scale > 0)) throw Error(name, fmt::format("mesh scale {} must be > 0", opt.scale));
  Assimp::Importer imp;
  const aiScene* s = imp.ReadFileFromMemory(data.data(), data.size(), kFlags, format.c_str());
  return std::move(convert(imp, s, name, opt, false)[0]);
}

std::string mjcf_mesh_asset(const std::string& name, const Mesh& m) {
  std::string v, f;
  v.reserve(m.vertices.size() * 30);
  for (const auto& p : m.vertices) v += fmt::format("{}{:.9g} {:.9g} {:.9g}", v.empty() ? "" : " ", p.x(), p.y(), p.z());
  for (const auto& t : m.faces) f += fmt::format("{}{} {} {}", f.empty() ? "" : " ", t[0], t[1], t[2]);
  return fmt::format("    <mesh name=\"{}\" vertex=\"{}\" face=\"{}\"/>\n", name, v, f);
}

std::string mjcf_mesh_geom(const std::string& geom_name, const std::string& mesh_name, double density,
                           const std::array<double, 4>& rgba) {
  return fmt::format("      <geom name=\"{}\" type=\"mesh\" mesh=\"{}\" density=\"{:.9g}\" rgba=\"{} {} {} {}\"/>\n", geom_name,
                     mesh_name, density, rgba[0], rgba[1], rgba[2], rgba[3]);
}

}  // namespace dq::sim
