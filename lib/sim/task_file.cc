// Tasks from YAML files (format: docs/TASKS.md). Parsing checks everything once, into a spec;
// each build() samples the spec's ranges from the seed in document order (per object: shape,
// colour, size, xy, z, yaw; then its parts) and writes the MJCF; phase conditions read the
// compiled cell.
#include "sim/task_file.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <numbers>
#include <optional>
#include <set>

#include "core/config.h"
#include "core/error.h"
#include "sim/internal/tasks.h"
#include "sim/mesh.h"

namespace dq::sim {

namespace {

using nlohmann::json;

// ---- reading, with the key named in every error ----

struct Reader {
  std::string where;

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw Error(where, fmt::format("{}: {}", key, what));
  }
  void keys(const json& j, const std::string& key, const std::set<std::string>& allowed) const {
    if (!j.is_object()) fail(key, "expected a map");
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (allowed.count(it.key())) continue;
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      fail(key.empty() ? it.key() : key + "." + it.key(), fmt::format("unknown key (expected one of: {})", list));
    }
  }
  double number(const json& j, const std::string& key, double lo = -1e300, double hi = 1e300) const {
    if (!j.is_number()) fail(key, fmt::format("expected a number, got {}", j.dump()));
    const double v = j.get<double>();
    if (!std::isfinite(v) || v < lo || v > hi) fail(key, fmt::format("{} is out of range [{}, {}]", v, lo, hi));
    return v;
  }
  std::string text(const json& j, const std::string& key) const {
    if (!j.is_string()) fail(key, fmt::format("expected a string, got {}", j.dump()));
    return j.get<std::string>();
  }
  std::vector<double> numbers(const json& j, const std::string& key, size_t n, double lo = -1e300, double hi = 1e300) const {
    if (!j.is_array() || j.size() != n) fail(key, fmt::format("expected a list of {} numbers, got {}", n, j.dump()));
    std::vector<double> v;
    for (size_t i = 0; i < n; ++i) v.push_back(number(j[i], fmt::format("{}[{}]", key, i), lo, hi));
    return v;
  }
};

// A value drawn from the seed: a number, or [lo, hi] (uniform).
struct Range {
  double lo = 0, hi = 0;
  double sample(Rng& rng) const { return lo == hi ? lo : rng.uniform(lo, hi); }
  bool random() const { return lo != hi; }
};

Range read_range(const Reader& r, const json& j, const std::string& key, double lo = -1e300, double hi = 1e300) {
  if (j.is_number()) {
    const double v = r.number(j, key, lo, hi);
    return {v, v};
  }
  if (j.is_array() && j.size() == 2 && j[0].is_number() && j[1].is_number()) {
    Range g{r.number(j[0], key + "[0]", lo, hi), r.number(j[1], key + "[1]", lo, hi)};
    if (g.lo > g.hi) r.fail(key, fmt::format("range [{}, {}] is empty", g.lo, g.hi));
    return g;
  }
  r.fail(key, fmt::format("expected a number or a range [lo, hi], got {}", j.dump()));
}

struct NamedColor {
  const char* name;
  double r, g, b;
};
constexpr NamedColor kColors[] = {{"red", 0.85, 0.15, 0.12},   {"yellow", 0.95, 0.8, 0.1}, {"green", 0.2, 0.7, 0.25},
                                  {"orange", 0.95, 0.5, 0.1},  {"purple", 0.55, 0.25, 0.7}, {"blue", 0.2, 0.35, 0.85},
                                  {"white", 0.92, 0.92, 0.9},  {"grey", 0.5, 0.5, 0.5},     {"black", 0.08, 0.08, 0.08},
                                  {"brown", 0.5, 0.32, 0.18}};

const NamedColor& color_named(const Reader& r, const std::string& name, const std::string& key) {
  for (const auto& c : kColors)
    if (name == c.name) return c;
  std::string list;
  for (const auto& c : kColors) list += (list.empty() ? "" : ", ") + std::string(c.name);
  r.fail(key, fmt::format("unknown colour '{}' (known: {})", name, list));
}

// A choice drawn from the seed: a fixed value, or {choose: [a, b, ...]} (uniform).
std::vector<std::string> read_choice(const Reader& r, const json& j, const std::string& key) {
  if (j.is_string()) return {j.get<std::string>()};
  if (j.is_object()) {
    r.keys(j, key, {"choose"});
    const json& c = j["choose"];
    if (!c.is_array() || c.empty()) r.fail(key + ".choose", "expected a non-empty list");
    std::vector<std::string> v;
    for (size_t i = 0; i < c.size(); ++i) v.push_back(r.text(c[i], fmt::format("{}.choose[{}]", key, i)));
    return v;
  }
  r.fail(key, fmt::format("expected a name or {{choose: [...]}}, got {}", j.dump()));
}

const std::set<std::string> kShapes = {"box", "cylinder", "sphere", "capsule", "mesh"};
// Size entries per primitive (half extents, MuJoCo's convention).
size_t size_count(const std::string& shape) {
  if (shape == "box") return 3;
  if (shape == "sphere") return 1;
  return 2;  // cylinder, capsule: radius, half height
}

struct JointSpec {
  std::string type = "free";  // free | fixed | hinge | slide
  std::string name;
  std::array<double, 3> axis{0, 0, 1}, pos{0, 0, 0};
  std::optional<std::array<double, 2>> range;  // hinge: degrees in the file, radians here
  double stiffness = 0, springref = 0, damping = 0, frictionloss = 0;
};

struct BodySpec {
  std::string name, key;           // key: where it is in the file (objects[1].parts[0])
  std::vector<std::string> shapes;  // one, or the choices
  std::map<std::string, std::vector<Range>> size;  // per shape
  std::vector<std::string> colors;  // named colours to choose from; empty: rgba
  std::array<double, 4> rgba{0.7, 0.7, 0.7, 1};
  double specular = 0.3;
  // Open box (a bin, a bowl, a tray): its inside's half width, wall height and thickness.
  bool open_box = false;
  double inner = 0, wall = 0, thick = 0.008;
  // Mesh: its parts (one part: MuJoCo's convex hull of the mesh). collision: hull (each part's
  // convex hull), box (the bounding box collides, the mesh is drawn).
  std::vector<Mesh> mesh;
  std::string collision = "hull";
  Range x, y, yaw;
  std::optional<Range> z;  // absent: resting on the table
  std::array<double, 3> pos{0, 0, 0};  // parts: relative to the parent
  std::string relative_to;             // top-level: xy (and yaw) offset from an earlier object's
  JointSpec joint;
  std::optional<double> mass, density;
  std::optional<std::array<double, 3>> friction;
  std::optional<int> condim;
  std::vector<BodySpec> parts;
  bool top = true;
};

struct Condition {
  std::string kind;  // contact | lifted | inside | at_rest | joint
  std::string object, region, joint;
  std::optional<double> min, max;  // contact counts; joint values (rad or m)
  double value = 0;                // lifted: height; at_rest: speed
  std::array<double, 3> center{}, half{};  // inside an explicit region
  bool region_box = false;
  std::string of;  // the explicit region is in this object's frame (empty: the base frame)
};

struct PhaseSpec {
  std::string name;
  std::vector<Condition> all;
};

struct Spec {
  std::string name, description;
  double time_limit = 30;
  std::vector<BodySpec> objects;
  std::vector<PhaseSpec> phases;
  Task::Script script;
};

// Every body (objects and their parts), depth first.
void each_body(const std::vector<BodySpec>& v, const std::function<void(const BodySpec&)>& f) {
  for (const auto& b : v) {
    f(b);
    each_body(b.parts, f);
  }
}
const BodySpec* find_body(const Spec& s, const std::string& name) {
  const BodySpec* found = nullptr;
  each_body(s.objects, [&](const BodySpec& b) {
    if (b.name == name) found = &b;
  });
  return found;
}

// Names that reach the MJCF (objects, parts, joints) and the task's own: a safe identifier —
// a letter or '_', then letters, digits, '_', '-' or '.', at most 64 — so nothing in a task file
// can break out of an XML attribute (a quote, '<', '&': an injected <include> was loaded).
void check_identifier(const Reader& r, const std::string& key, const std::string& name, const char* what) {
  const auto ok_first = [](char c) { return std::isalpha(static_cast<unsigned char>(c)) || c == '_'; };
  const auto ok = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.'; };
  if (name.empty() || name.size() > 64 || !ok_first(name[0]) || !std::all_of(name.begin(), name.end(), ok)) {
    std::string shown;
    for (size_t i = 0; i < name.size() && i < 40; ++i)
      shown += std::isprint(static_cast<unsigned char>(name[i])) ? name[i] : '?';
    r.fail(key, fmt::format("'{}{}' cannot name {}: a letter or '_', then letters, digits, '_', '-' or '.' (at most 64)",
                            shown, name.size() > 40 ? "..." : "", what));
  }
}

JointSpec read_joint(const Reader& r, const json& j, const std::string& key, const std::string& body, bool top) {
  JointSpec js;
  if (j.is_string()) {
    js.type = j.get<std::string>();
    if (js.type != "free" && js.type != "fixed")
      r.fail(key, fmt::format("'{}': expected free, fixed or a map {{type: hinge|slide, ...}}", js.type));
  } else {
    r.keys(j, key, {"type", "name", "axis", "pos", "range", "stiffness", "springref", "damping", "frictionloss"});
    if (!j.contains("type")) r.fail(key + ".type", "missing (hinge or slide)");
    js.type = r.text(j["type"], key + ".type");
    if (js.type != "hinge" && js.type != "slide") r.fail(key + ".type", fmt::format("'{}': expected hinge or slide", js.type));
    const double unit = js.type == "hinge" ? std::numbers::pi / 180 : 1.0;  // degrees in the file
    if (j.contains("axis")) {
      auto a = r.numbers(j["axis"], key + ".axis", 3);
      const double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
      if (n < 1e-9) r.fail(key + ".axis", "is zero");
      js.axis = {a[0] / n, a[1] / n, a[2] / n};
    }
    if (j.contains("pos")) {
      auto p = r.numbers(j["pos"], key + ".pos", 3, -5, 5);
      js.pos = {p[0], p[1], p[2]};
    }
    if (j.contains("range")) {
      auto g = r.numbers(j["range"], key + ".range", 2);
      if (g[0] >= g[1]) r.fail(key + ".range", "lower limit is not below the upper");
      js.range = std::array<double, 2>{g[0] * unit, g[1] * unit};
    }
    if (j.contains("stiffness")) js.stiffness = r.number(j["stiffness"], key + ".stiffness", 0);
    if (j.contains("springref")) js.springref = r.number(j["springref"], key + ".springref") * unit;
    if (j.contains("damping")) js.damping = r.number(j["damping"], key + ".damping", 0);
    if (j.contains("frictionloss")) js.frictionloss = r.number(j["frictionloss"], key + ".frictionloss", 0);
  }
  if (js.type == "free" && !top) r.fail(key, "a part cannot be free (only a top-level object)");
  js.name = body + "_" + (js.type == "free" ? "free" : js.type);
  if (j.is_object() && j.contains("name")) {
    js.name = r.text(j["name"], key + ".name");
    check_identifier(r, key + ".name", js.name, "a joint");
  }
  return js;
}

BodySpec read_body(const Reader& r, const json& j, const std::string& key, const std::string& base_dir, bool top,
                   std::set<std::string>& names) {
  std::set<std::string> allowed = {"name",  "shape",   "size",     "mesh",   "open_box", "color", "rgba", "specular",
                                   "joint", "mass",    "density",  "friction", "condim", "parts"};
  if (top) allowed.insert({"xy", "z", "yaw", "relative_to"});
  else allowed.insert("pos");
  r.keys(j, key, allowed);
  BodySpec b;
  b.key = key;
  b.top = top;
  if (!j.contains("name")) r.fail(key + ".name", "missing");
  b.name = r.text(j["name"], key + ".name");
  static const std::set<std::string> reserved = {"world", "table", "hand", "arm", "base"};
  check_identifier(r, key + ".name", b.name, "an object");
  if (reserved.count(b.name)) r.fail(key + ".name", fmt::format("'{}' cannot name an object (the cell uses it)", b.name));
  if (!names.insert(b.name).second) r.fail(key + ".name", fmt::format("'{}' is used twice", b.name));

  const int kinds = j.contains("shape") + j.contains("open_box") + j.contains("mesh");
  if (kinds != 1) r.fail(key, "needs exactly one of shape, mesh, open_box");
  if (j.contains("open_box")) {
    const json& o = j["open_box"];
    r.keys(o, key + ".open_box", {"inner_half_width", "wall_height", "thickness"});
    for (const char* k : {"inner_half_width", "wall_height"})
      if (!o.contains(k)) r.fail(key + ".open_box." + k, "missing");
    b.open_box = true;
    b.inner = r.number(o["inner_half_width"], key + ".open_box.inner_half_width", 0.005, 1.0);
    b.wall = r.number(o["wall_height"], key + ".open_box.wall_height", 0.005, 1.0);
    if (o.contains("thickness")) b.thick = r.number(o["thickness"], key + ".open_box.thickness", 0.001, 0.1);
    if (!top) r.fail(key + ".open_box", "only a top-level object can be an open box");
  } else if (j.contains("mesh")) {
    const json& m = j["mesh"];
    std::string file;
    MeshOptions mo;
    bool parts = false;
    if (m.is_string()) {
      file = m.get<std::string>();
    } else {
      r.keys(m, key + ".mesh", {"file", "scale", "parts", "collision"});
      if (m.contains("collision")) {
        b.collision = r.text(m["collision"], key + ".mesh.collision");
        if (b.collision != "hull" && b.collision != "box")
          r.fail(key + ".mesh.collision", fmt::format("'{}': expected hull or box", b.collision));
      }
      if (!m.contains("file")) r.fail(key + ".mesh.file", "missing");
      file = r.text(m["file"], key + ".mesh.file");
      if (m.contains("scale")) mo.scale = r.number(m["scale"], key + ".mesh.scale", 1e-6, 1e3);
      if (m.contains("parts")) {
        if (!m["parts"].is_boolean()) r.fail(key + ".mesh.parts", "expected true or false");
        parts = m["parts"].get<bool>();
      }
    }
    const std::string path = std::filesystem::path(file).is_absolute() ? file : (std::filesystem::path(base_dir) / file).string();
    // Mesh errors name the mesh file; say which key of the task file asked for it.
    try {
      b.mesh = parts ? load_mesh_parts(path, mo) : std::vector<Mesh>{load_mesh(path, mo)};
    } catch (const Error& e) {
      r.fail(key + ".mesh", e.message());
    }
    // Centred on its bounding box, like a primitive: the object's position is its centre.
    Eigen::Vector3d lo = b.mesh[0].min(), hi = b.mesh[0].max();
    for (const auto& part : b.mesh) lo = lo.cwiseMin(part.min()), hi = hi.cwiseMax(part.max());
    const Eigen::Vector3d centre = (lo + hi) / 2;
    for (auto& part : b.mesh)
      for (auto& v : part.vertices) v -= centre;
    b.shapes = {"mesh"};
  } else {
    b.shapes = read_choice(r, j["shape"], key + ".shape");
    for (const auto& s : b.shapes)
      if (!kShapes.count(s) || s == "mesh") r.fail(key + ".shape", fmt::format("'{}': expected box, cylinder, sphere or capsule", s));
    if (!j.contains("size")) r.fail(key + ".size", "missing");
    const json& sz = j["size"];
    auto read_sizes = [&](const json& v, const std::string& shape, const std::string& k) {
      const size_t n = size_count(shape);
      if (!v.is_array() || v.size() != n)
        r.fail(k, fmt::format("a {} takes {} size value{} (half extents; ranges allowed), got {}", shape, n, n > 1 ? "s" : "", v.dump()));
      std::vector<Range> out;
      for (size_t i = 0; i < n; ++i) out.push_back(read_range(r, v[i], fmt::format("{}[{}]", k, i), 0.001, 2.0));
      return out;
    };
    if (sz.is_object()) {
      r.keys(sz, key + ".size", std::set<std::string>(b.shapes.begin(), b.shapes.end()));
      for (const auto& s : b.shapes) {
        if (!sz.contains(s)) r.fail(key + ".size." + s, "missing");
        b.size[s] = read_sizes(sz[s], s, key + ".size." + s);
      }
    } else {
      if (b.shapes.size() != 1) r.fail(key + ".size", "give one size list per shape choice ({box: [...], cylinder: [...]})");
      b.size[b.shapes[0]] = read_sizes(sz, b.shapes[0], key + ".size");
    }
  }
  if (j.contains("color") && j.contains("rgba")) r.fail(key, "give color or rgba, not both");
  if (j.contains("color")) {
    b.colors = read_choice(r, j["color"], key + ".color");
    for (const auto& c : b.colors) color_named(r, c, key + ".color");
  }
  if (j.contains("rgba")) {
    auto v = r.numbers(j["rgba"], key + ".rgba", 4, 0, 1);
    b.rgba = {v[0], v[1], v[2], v[3]};
  }
  if (j.contains("specular")) b.specular = r.number(j["specular"], key + ".specular", 0, 1);
  if (top) {
    if (!j.contains("xy")) r.fail(key + ".xy", "missing");
    const json& xy = j["xy"];
    if (!xy.is_array() || xy.size() != 2) r.fail(key + ".xy", fmt::format("expected [x, y] (each a number or a range), got {}", xy.dump()));
    b.x = read_range(r, xy[0], key + ".xy[0]", -2, 2);
    b.y = read_range(r, xy[1], key + ".xy[1]", -2, 2);
    if (j.contains("z")) b.z = read_range(r, j["z"], key + ".z", -1, 3);
    if (j.contains("relative_to")) {
      b.relative_to = r.text(j["relative_to"], key + ".relative_to");
      if (!names.count(b.relative_to) || b.relative_to == b.name)
        r.fail(key + ".relative_to", fmt::format("'{}' is not an object listed before this one", b.relative_to));
    }
    if (j.contains("yaw")) {
      Range g = read_range(r, j["yaw"], key + ".yaw", -360, 360);  // degrees
      b.yaw = {g.lo * std::numbers::pi / 180, g.hi * std::numbers::pi / 180};
    }
  } else if (j.contains("pos")) {
    auto p = r.numbers(j["pos"], key + ".pos", 3, -5, 5);
    b.pos = {p[0], p[1], p[2]};
  }
  const bool default_free = top && !b.open_box;
  b.joint = j.contains("joint") ? read_joint(r, j["joint"], key + ".joint", b.name, top)
                                : read_joint(r, json(default_free ? "free" : "fixed"), key + ".joint", b.name, top);
  if (b.open_box && b.joint.type != "fixed") r.fail(key + ".joint", "an open box is fixed to the table");
  if (j.contains("mass") && j.contains("density")) r.fail(key, "give mass or density, not both");
  if (j.contains("mass")) b.mass = r.number(j["mass"], key + ".mass", 1e-5, 100);
  if (j.contains("density")) b.density = r.number(j["density"], key + ".density", 1, 50000);
  if (j.contains("friction")) {
    auto f = r.numbers(j["friction"], key + ".friction", 3, 0, 10);
    b.friction = std::array<double, 3>{f[0], f[1], f[2]};
  }
  if (j.contains("condim")) {
    const double c = r.number(j["condim"], key + ".condim");
    if (c != 1 && c != 3 && c != 4 && c != 6) r.fail(key + ".condim", fmt::format("{}: expected 1, 3, 4 or 6", c));
    b.condim = static_cast<int>(c);
  }
  if (j.contains("parts")) {
    const json& p = j["parts"];
    if (!p.is_array()) r.fail(key + ".parts", "expected a list of parts");
    if (b.open_box) r.fail(key + ".parts", "an open box has no parts");
    for (size_t i = 0; i < p.size(); ++i)
      b.parts.push_back(read_body(r, p[i], fmt::format("{}.parts[{}]", key, i), base_dir, false, names));
  }
  return b;
}

Condition read_condition(const Reader& r, const json& j, const std::string& key, const Spec& s) {
  if (!j.is_object() || j.size() != 1)
    r.fail(key, "expected one condition: contact, lifted, inside, at_rest or joint");
  Condition c;
  c.kind = j.begin().key();
  const json& a = j.begin().value();
  const std::string k = key + "." + c.kind;
  auto movable = [&](const std::string& kk) {
    if (!a.contains("object")) r.fail(kk + ".object", "missing");
    c.object = r.text(a["object"], kk + ".object");
    const BodySpec* b = find_body(s, c.object);
    if (!b) r.fail(kk + ".object", fmt::format("no object '{}'", c.object));
    if (b->open_box) r.fail(kk + ".object", fmt::format("'{}' is an open box (fixed)", c.object));
    return b;
  };
  if (c.kind == "contact") {
    r.keys(a, k, {"object", "min", "max"});
    movable(k);
    if (!a.contains("min") && !a.contains("max")) r.fail(k, "needs min or max (hand contacts with the object)");
    if (a.contains("min")) c.min = r.number(a["min"], k + ".min", 0, 1000);
    if (a.contains("max")) c.max = r.number(a["max"], k + ".max", 0, 1000);
  } else if (c.kind == "lifted") {
    r.keys(a, k, {"object", "height"});
    const BodySpec* b = movable(k);
    if (!b->top || b->joint.type != "free") r.fail(k + ".object", fmt::format("'{}' is not a free object", c.object));
    c.value = a.contains("height") ? r.number(a["height"], k + ".height", 0, 2) : 0.03;
  } else if (c.kind == "at_rest") {
    r.keys(a, k, {"object", "speed"});
    movable(k);
    c.value = a.contains("speed") ? r.number(a["speed"], k + ".speed", 0, 10) : 0.05;
  } else if (c.kind == "inside") {
    r.keys(a, k, {"object", "region", "center", "half_size", "of"});
    movable(k);
    if (a.contains("region")) {
      if (a.contains("center") || a.contains("half_size")) r.fail(k, "give region or center + half_size, not both");
      c.region = r.text(a["region"], k + ".region");
      const BodySpec* reg = find_body(s, c.region);
      if (!reg || !reg->open_box) r.fail(k + ".region", fmt::format("'{}' is not an open box of this task", c.region));
    } else {
      if (!a.contains("center") || !a.contains("half_size")) r.fail(k, "needs region (an open box) or center and half_size");
      auto ce = r.numbers(a["center"], k + ".center", 3, -5, 5);
      auto h = r.numbers(a["half_size"], k + ".half_size", 3, 0, 5);
      c.center = {ce[0], ce[1], ce[2]};
      c.half = {h[0], h[1], h[2]};
      c.region_box = true;
      if (a.contains("of")) {
        c.of = r.text(a["of"], k + ".of");
        if (!find_body(s, c.of)) r.fail(k + ".of", fmt::format("no object '{}'", c.of));
      }
    }
  } else if (c.kind == "joint") {
    r.keys(a, k, {"name", "above", "below"});
    if (!a.contains("name")) r.fail(k + ".name", "missing");
    c.joint = r.text(a["name"], k + ".name");
    const JointSpec* js = nullptr;
    each_body(s.objects, [&](const BodySpec& b) {
      if (b.joint.name == c.joint && (b.joint.type == "hinge" || b.joint.type == "slide")) js = &b.joint;
    });
    if (!js) r.fail(k + ".name", fmt::format("no hinge or slide joint '{}'", c.joint));
    if (!a.contains("above") && !a.contains("below")) r.fail(k, "needs above or below");
    const double unit = js->type == "hinge" ? std::numbers::pi / 180 : 1.0;
    if (a.contains("above")) c.min = r.number(a["above"], k + ".above") * unit;
    if (a.contains("below")) c.max = r.number(a["below"], k + ".below") * unit;
  } else {
    r.fail(k, "unknown condition (expected contact, lifted, inside, at_rest or joint)");
  }
  return c;
}

Spec read_spec(const json& doc, const std::string& where, const std::string& base_dir) {
  Reader r{where};
  r.keys(doc, "", {"name", "description", "time_limit", "objects", "phases", "operator"});
  Spec s;
  if (!doc.contains("name")) r.fail("name", "missing");
  s.name = r.text(doc["name"], "name");
  check_identifier(r, "name", s.name, "a task");
  if (doc.contains("description")) s.description = r.text(doc["description"], "description");
  if (doc.contains("time_limit")) s.time_limit = r.number(doc["time_limit"], "time_limit", 1, 3600);
  if (!doc.contains("objects") || !doc["objects"].is_array() || doc["objects"].empty()) r.fail("objects", "expected a non-empty list");
  std::set<std::string> names;
  for (size_t i = 0; i < doc["objects"].size(); ++i)
    s.objects.push_back(read_body(r, doc["objects"][i], fmt::format("objects[{}]", i), base_dir, true, names));
  std::set<std::string> joints;
  each_body(s.objects, [&](const BodySpec& b) {
    if (b.joint.type != "fixed" && !joints.insert(b.joint.name).second) r.fail(b.key + ".joint", fmt::format("joint name '{}' is used twice", b.joint.name));
  });
  if (!doc.contains("phases") || !doc["phases"].is_array() || doc["phases"].empty()) r.fail("phases", "expected a non-empty list");
  for (size_t i = 0; i < doc["phases"].size(); ++i) {
    const json& p = doc["phases"][i];
    const std::string k = fmt::format("phases[{}]", i);
    r.keys(p, k, {"name", "all"});
    PhaseSpec ph;
    if (!p.contains("name")) r.fail(k + ".name", "missing");
    ph.name = r.text(p["name"], k + ".name");
    if (!p.contains("all") || !p["all"].is_array() || p["all"].empty()) r.fail(k + ".all", "expected a non-empty list of conditions");
    for (size_t c = 0; c < p["all"].size(); ++c) ph.all.push_back(read_condition(r, p["all"][c], fmt::format("{}.all[{}]", k, c), s));
    for (const auto& q : s.phases)
      if (q.name == ph.name) r.fail(k + ".name", fmt::format("phase '{}' is listed twice", ph.name));
    s.phases.push_back(std::move(ph));
  }
  if (doc.contains("operator")) {
    const json& o = doc["operator"];
    if (!o.is_object() || !o.contains("script")) r.fail("operator.script", "missing");
    s.script.name = r.text(o["script"], "operator.script");
    // Each script's roles: the bodies it acts on, and what they must be.
    struct Role {
      const char* name;
      const char* kind;  // free | open_box | any | joint (a hinge or slide)
    };
    std::vector<Role> roles;
    if (s.script.name == "pick_place") roles = {{"object", "free"}, {"container", "open_box"}};
    else if (s.script.name == "toast_bread") roles = {{"slice", "free"}, {"toaster", "any"}, {"lever", "joint"}};
    else r.fail("operator.script", fmt::format("'{}': the scripts a task file can use: pick_place, toast_bread", s.script.name));
    std::set<std::string> allowed = {"script"};
    for (const auto& role : roles) allowed.insert(role.name);
    r.keys(o, "operator", allowed);
    for (const auto& role : roles) {
      const std::string k = std::string("operator.") + role.name;
      if (!o.contains(role.name)) r.fail(k, "missing");
      const std::string n = r.text(o[role.name], k);
      const BodySpec* b = find_body(s, n);
      const std::string kind = role.kind;
      const bool ok = b && (kind == "any" || (kind == "free" && b->top && b->joint.type == "free") ||
                            (kind == "open_box" && b->open_box) ||
                            (kind == "joint" && (b->joint.type == "hinge" || b->joint.type == "slide")));
      const char* what = kind == "free" ? "a free object" : kind == "open_box" ? "an open box" : kind == "joint" ? "a part on a hinge or slide" : "an object";
      if (!ok) r.fail(k, fmt::format("'{}' is not {} of this task", n, what));
      s.script.roles[role.name] = n;
    }
  } else {
    s.script.name = "";  // no scripted operator: policies and a real rig only
  }
  return s;
}

// ---- the task ----

struct Drawn {  // one body's sampled values
  std::string shape, color;
  std::array<double, 3> size{};  // half extents (cylinder, capsule: r r h; sphere: r r r)
  std::array<double, 4> rgba{};
  double x = 0, y = 0, z = 0, yaw = 0;
  double rest = 0;  // the origin's height where it was placed (lifted counts from here)
};

class FileTask : public Task {
 public:
  explicit FileTask(Spec s) : s_(std::move(s)) {}
  std::string name() const override { return s_.name; }
  std::string description() const override { return s_.description; }
  std::vector<std::string> phases() const override {
    std::vector<std::string> v;
    for (const auto& p : s_.phases) v.push_back(p.name);
    return v;
  }
  double time_limit() const override { return s_.time_limit; }
  Script script() const override { return s_.script; }

  SceneSpec build(Rng& rng) override {
    drawn_.clear();
    SceneSpec scene;
    for (const auto& b : s_.objects) emit(b, rng, scene, 1);
    return scene;
  }

  void bind(const Cell& cell) override {
    hand_ = cell.body("hand");
    table_geom_ = cell.geom("table");
    ids_.clear();
    each_body(s_.objects, [&](const BodySpec& b) { ids_[b.name] = cell.body(b.name); });
    qpos_.clear();
    each_body(s_.objects, [&](const BodySpec& b) {
      if (b.joint.type == "hinge" || b.joint.type == "slide") qpos_[b.joint.name] = cell.model()->jnt_qposadr[cell.joint(b.joint.name)];
    });
  }

  bool phase_condition(int i, const Cell& cell) const override {
    for (const auto& c : s_.phases[i].all)
      if (!holds(c, cell)) return false;
    return true;
  }

  nlohmann::json layout() const override {
    json j = json::object();
    each_body(s_.objects, [&](const BodySpec& b) {
      const Drawn& d = drawn_.at(b.name);
      json o;
      if (b.open_box) {
        o = {{"inner_half_width", b.inner}, {"wall_height", b.wall}};
      } else {
        o = {{"shape", d.shape}, {"size", d.size}};
        if (!d.color.empty()) o["color"] = d.color;
      }
      if (b.top) {
        o["xy"] = std::array<double, 2>{d.x, d.y};
        if (!b.open_box) o["yaw"] = d.yaw;
      }
      j[b.name] = o;
    });
    return j;
  }

  nlohmann::json state(const Cell& cell) const override {
    json j = json::object();
    each_body(s_.objects, [&](const BodySpec& b) {
      if (b.joint.type == "fixed") return;
      if (b.joint.type == "free") {
        Eigen::Vector3d p = body_state::pos(cell, ids_.at(b.name));
        j[b.name + "_pos"] = {p.x(), p.y(), p.z()};
      } else {
        j[b.joint.name] = cell.data()->qpos[qpos_.at(b.joint.name)];
      }
      j[b.name + "_hand_contacts"] = body_state::contacts_between(cell, hand_, ids_.at(b.name));
    });
    return j;
  }

 private:
  static std::string indent(int depth) { return std::string(4 + 2 * depth, ' '); }

  // Samples one body (document order: shape, colour, size, xy, z, yaw) and writes it.
  void emit(const BodySpec& b, Rng& rng, SceneSpec& scene, int depth) {
    Drawn d;
    const std::string in = indent(depth);
    if (b.open_box) {
      d.x = b.x.sample(rng);
      d.y = b.y.sample(rng);
      drawn_[b.name] = d;
      scene.assets += fmt::format("    <material name=\"{}\" rgba=\"{:.3f} {:.3f} {:.3f} {:.3f}\" specular=\"{}\"/>\n", b.name,
                                  b.rgba[0], b.rgba[1], b.rgba[2], b.rgba[3], b.specular);
      scene.worldbody += internal::mjcf_open_box(b.name, d.x, d.y, b.inner, b.wall, b.thick, b.name);
      return;
    }
    d.shape = b.shapes.size() == 1 ? b.shapes[0] : b.shapes[rng.below(b.shapes.size())];
    d.rgba = b.rgba;
    if (!b.colors.empty()) {
      d.color = b.colors.size() == 1 ? b.colors[0] : b.colors[rng.below(b.colors.size())];
      const NamedColor& c = color_named(Reader{}, d.color, "");
      d.rgba = {c.r, c.g, c.b, 1};
    }
    double bottom = 0;  // the body origin's height above its lowest point
    if (d.shape == "mesh") {
      Eigen::Vector3d lo = b.mesh[0].min(), hi = b.mesh[0].max();
      for (const auto& m : b.mesh) lo = lo.cwiseMin(m.min()), hi = hi.cwiseMax(m.max());
      d.size = {(hi.x() - lo.x()) / 2, (hi.y() - lo.y()) / 2, (hi.z() - lo.z()) / 2};
      bottom = -lo.z();
    } else {
      const auto& sz = b.size.at(d.shape);
      if (d.shape == "box") {
        d.size = {sz[0].sample(rng), sz[1].sample(rng), sz[2].sample(rng)};
        bottom = d.size[2];
      } else if (d.shape == "sphere") {
        const double r = sz[0].sample(rng);
        d.size = {r, r, r};
        bottom = r;
      } else {
        const double r = sz[0].sample(rng);
        const double h = sz[1].sample(rng);
        d.size = {r, r, h};
        bottom = d.shape == "capsule" ? h + r : h;
      }
    }
    if (b.top) {
      d.x = b.x.sample(rng);
      d.y = b.y.sample(rng);
      d.z = b.z ? b.z->sample(rng) : bottom + 0.001;
      d.rest = b.z ? d.z : bottom;
      d.yaw = b.yaw.sample(rng);
      if (!b.relative_to.empty()) {
        // Offsets in the other object's frame (its yaw turns them), its yaw added.
        const Drawn& o = drawn_.at(b.relative_to);
        const double c = std::cos(o.yaw), sn = std::sin(o.yaw);
        const double dx = d.x, dy = d.y;
        d.x = o.x + c * dx - sn * dy;
        d.y = o.y + sn * dx + c * dy;
        d.yaw += o.yaw;
      }
    }
    drawn_[b.name] = d;

    scene.assets += fmt::format("    <material name=\"{}\" rgba=\"{:.3f} {:.3f} {:.3f} {:.3f}\" specular=\"{}\"/>\n", b.name,
                                d.rgba[0], d.rgba[1], d.rgba[2], d.rgba[3], b.specular);
    if (b.top)
      scene.worldbody += fmt::format("{}<body name=\"{}\" pos=\"{:.4f} {:.4f} {:.4f}\" euler=\"0 0 {:.4f}\">\n", in, b.name, d.x,
                                     d.y, d.z, d.yaw);
    else
      scene.worldbody += fmt::format("{}<body name=\"{}\" pos=\"{:.4f} {:.4f} {:.4f}\">\n", in, b.name, b.pos[0], b.pos[1], b.pos[2]);
    const JointSpec& js = b.joint;
    if (js.type == "free") {
      scene.worldbody += fmt::format("{}  <freejoint name=\"{}\"/>\n", in, js.name);
    } else if (js.type != "fixed") {
      std::string extra;
      if (js.range) extra += fmt::format(" limited=\"true\" range=\"{:.6f} {:.6f}\"", (*js.range)[0], (*js.range)[1]);
      if (js.stiffness > 0) extra += fmt::format(" stiffness=\"{}\" springref=\"{:.6f}\"", js.stiffness, js.springref);
      if (js.damping > 0) extra += fmt::format(" damping=\"{}\"", js.damping);
      if (js.frictionloss > 0) extra += fmt::format(" frictionloss=\"{}\"", js.frictionloss);
      scene.worldbody += fmt::format("{}  <joint name=\"{}\" type=\"{}\" axis=\"{} {} {}\" pos=\"{} {} {}\"{}/>\n", in, js.name,
                                     js.type, js.axis[0], js.axis[1], js.axis[2], js.pos[0], js.pos[1], js.pos[2], extra);
    }
    std::string phys;
    if (b.mass) phys += fmt::format(" mass=\"{}\"", *b.mass / static_cast<double>(d.shape == "mesh" ? b.mesh.size() : 1));
    if (b.density) phys += fmt::format(" density=\"{}\"", *b.density);
    if (b.condim) phys += fmt::format(" condim=\"{}\"", *b.condim);
    if (b.friction) phys += fmt::format(" friction=\"{} {} {}\"", (*b.friction)[0], (*b.friction)[1], (*b.friction)[2]);
    if (d.shape == "mesh") {
      const bool box = b.collision == "box";
      for (size_t k = 0; k < b.mesh.size(); ++k) {
        const std::string mesh_name = b.mesh.size() == 1 ? b.name + "_mesh" : fmt::format("{}_mesh{}", b.name, k);
        scene.assets += mjcf_mesh_asset(mesh_name, b.mesh[k]);
        const std::string geom_name = b.mesh.size() == 1 ? b.name + "_geom" : fmt::format("{}_geom{}", b.name, k);
        // collision: box — the mesh is only drawn (no contacts, no mass); its bounding box collides.
        scene.worldbody += fmt::format("{}  <geom name=\"{}\" type=\"mesh\" mesh=\"{}\" material=\"{}\"{}/>\n", in,
                                       box ? geom_name + "_visual" : geom_name, mesh_name, b.name,
                                       box ? std::string(" contype=\"0\" conaffinity=\"0\" group=\"1\" mass=\"0\"") : phys);
      }
      if (box)
        scene.worldbody += fmt::format("{}  <geom name=\"{}_geom\" type=\"box\" size=\"{:.4f} {:.4f} {:.4f}\" rgba=\"0 0 0 0\" group=\"3\"{}/>\n",
                                       in, b.name, d.size[0], d.size[1], d.size[2], phys);
    } else {
      const std::string size = d.shape == "box"      ? fmt::format("{:.4f} {:.4f} {:.4f}", d.size[0], d.size[1], d.size[2])
                               : d.shape == "sphere" ? fmt::format("{:.4f}", d.size[0])
                                                     : fmt::format("{:.4f} {:.4f}", d.size[0], d.size[2]);
      scene.worldbody += fmt::format("{}  <geom name=\"{}_geom\" type=\"{}\" size=\"{}\" material=\"{}\"{}/>\n", in, b.name,
                                     d.shape, size, b.name, phys);
    }
    for (const auto& p : b.parts) emit(p, rng, scene, depth + 1);
    scene.worldbody += fmt::format("{}</body>\n", in);
  }

  bool holds(const Condition& c, const Cell& cell) const {
    const mjData* d = cell.data();
    if (c.kind == "joint") {
      const double q = d->qpos[qpos_.at(c.joint)];
      return (!c.min || q >= *c.min) && (!c.max || q <= *c.max);
    }
    const int body = ids_.at(c.object);
    if (c.kind == "contact") {
      const int n = body_state::contacts_between(cell, hand_, body);
      return (!c.min || n >= *c.min) && (!c.max || n <= *c.max);
    }
    if (c.kind == "at_rest") {
      const double* v = d->cvel + 6 * body;  // rotational, then translational
      return Eigen::Vector3d(v[3], v[4], v[5]).norm() < c.value;
    }
    const Eigen::Vector3d p = body_state::pos(cell, body);
    if (c.kind == "lifted") {
      // Off the table, its origin `height` above where it rests on the table.
      if (body_state::touching(cell, table_geom_, body)) return false;
      return p.z() > drawn_.at(c.object).rest + c.value;
    }
    // inside
    if (c.region_box) {
      Eigen::Vector3d local = p;
      if (!c.of.empty()) {
        const int o = ids_.at(c.of);
        local = body_state::quat(cell, o).conjugate() * (p - body_state::pos(cell, o));
      }
      for (int k = 0; k < 3; ++k)
        if (std::abs(local[k] - c.center[k]) > c.half[k]) return false;
      return true;
    }
    const BodySpec* reg = find_body(s_, c.region);
    const Eigen::Vector3d bp = body_state::pos(cell, ids_.at(c.region));
    return std::abs(p.x() - bp.x()) < reg->inner && std::abs(p.y() - bp.y()) < reg->inner && p.z() < reg->wall;
  }

  Spec s_;
  std::map<std::string, Drawn> drawn_;
  std::map<std::string, int> ids_;
  std::map<std::string, int> qpos_;
  int hand_ = -1, table_geom_ = -1;
};

}  // namespace

bool is_task_file(const std::string& name) {
  auto ends = [&](const char* s) {
    const std::string e(s);
    return name.size() > e.size() && name.compare(name.size() - e.size(), e.size(), e) == 0;
  };
  return ends(".yaml") || ends(".yml");
}

std::unique_ptr<Task> parse_task_file(const nlohmann::json& doc, const std::string& where, const std::string& base_dir) {
  return std::make_unique<FileTask>(read_spec(doc, where, base_dir));
}

std::unique_ptr<Task> load_task_file(const std::string& path) {
  if (!std::filesystem::exists(path)) throw Error(path, "no such task file");
  const std::string dir = std::filesystem::path(path).parent_path().string();
  return parse_task_file(config::load_yaml(path), path, dir.empty() ? "." : dir);
}

}  // namespace dq::sim
