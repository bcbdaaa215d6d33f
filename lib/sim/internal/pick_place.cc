// pick_place ("Collect Toy"): grasp a toy on the table and place it in a bin.
// Phases: grasp (toy held by the hand, lifted off the table), place (toy resting inside
// the bin, released).
#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "sim/internal/tasks.h"

namespace dq::sim::internal {
namespace {

constexpr double kBinInner = 0.075;  // half width of the bin's inside (m)
constexpr double kBinWall = 0.055;   // wall height
constexpr double kBinThick = 0.008;

struct ToyColor {
  const char* name;
  double r, g, b;
};
constexpr ToyColor kColors[] = {{"red", 0.85, 0.15, 0.12}, {"yellow", 0.95, 0.8, 0.1},
                                {"green", 0.2, 0.7, 0.25}, {"orange", 0.95, 0.5, 0.1},
                                {"purple", 0.55, 0.25, 0.7}};

class PickPlace : public Task {
 public:
  std::string name() const override { return "pick_place"; }
  std::string description() const override { return "grasp a toy and place it in a bin"; }
  std::vector<std::string> phases() const override { return {"grasp", "place"}; }
  double time_limit() const override { return 30.0; }

  SceneSpec build(Rng& rng) override {
    shape_ = rng.below(2) == 0 ? "box" : "cylinder";
    color_ = kColors[rng.below(std::size(kColors))];
    if (shape_ == "box") {
      size_ = {rng.uniform(0.016, 0.021), rng.uniform(0.016, 0.021), rng.uniform(0.018, 0.026)};
    } else {
      double r = rng.uniform(0.016, 0.020);
      size_ = {r, r, rng.uniform(0.018, 0.026)};
    }
    toy_xy_ = {rng.uniform(0.42, 0.54), rng.uniform(-0.20, -0.02)};
    toy_yaw_ = rng.uniform(-0.6, 0.6);
    bin_xy_ = {rng.uniform(0.44, 0.56), rng.uniform(0.16, 0.25)};
    SceneSpec s;
    s.assets = fmt::format(
        "    <material name=\"toy\" rgba=\"{:.3f} {:.3f} {:.3f} 1\" specular=\"0.3\"/>\n"
        "    <material name=\"bin\" rgba=\"0.25 0.45 0.75 1\" specular=\"0.2\"/>\n",
        color_.r, color_.g, color_.b);
    std::string geom = shape_ == "box"
                           ? fmt::format("type=\"box\" size=\"{:.4f} {:.4f} {:.4f}\"", size_[0], size_[1], size_[2])
                           : fmt::format("type=\"cylinder\" size=\"{:.4f} {:.4f}\"", size_[0], size_[2]);
    s.worldbody += fmt::format(
        "    <body name=\"toy\" pos=\"{:.4f} {:.4f} {:.4f}\" euler=\"0 0 {:.4f}\">\n"
        "      <freejoint name=\"toy_free\"/>\n"
        "      <geom name=\"toy_geom\" {} material=\"toy\" mass=\"0.06\" condim=\"6\" friction=\"1.0 0.02 0.004\"/>\n"
        "    </body>\n",
        toy_xy_[0], toy_xy_[1], size_[2] + 0.001, toy_yaw_, geom);
    s.worldbody += mjcf_open_box("bin", bin_xy_[0], bin_xy_[1], kBinInner, kBinWall, kBinThick, "bin");
    return s;
  }

  void bind(const Cell& cell) override {
    toy_ = cell.body("toy");
    bin_ = cell.body("bin");
    hand_ = cell.body("hand");
    table_ = cell.body("world");
    table_geom_ = cell.geom("table");
  }

  bool phase_condition(int i, const Cell& cell) const override {
    Eigen::Vector3d p = body_state::pos(cell, toy_);
    int hand_contacts = body_state::contacts_between(cell, hand_, toy_);
    bool on_table = false;
    const mjData* d = cell.data();
    for (int k = 0; k < d->ncon; ++k) {
      int g1 = d->contact[k].geom1, g2 = d->contact[k].geom2;
      int b1 = cell.model()->geom_bodyid[g1], b2 = cell.model()->geom_bodyid[g2];
      if ((g1 == table_geom_ && b2 == toy_) || (g2 == table_geom_ && b1 == toy_)) on_table = true;
    }
    if (i == 0) return hand_contacts >= 2 && !on_table && p.z() > size_[2] + 0.03;
    // place: inside the bin's footprint, below its rim, released and at rest.
    Eigen::Vector3d b = body_state::pos(cell, bin_);
    const double* v = d->cvel + 6 * toy_;  // rotational, then translational
    double speed = Eigen::Vector3d(v[3], v[4], v[5]).norm();
    return std::abs(p.x() - b.x()) < kBinInner && std::abs(p.y() - b.y()) < kBinInner && p.z() < kBinWall &&
           hand_contacts == 0 && speed < 0.05;
  }

  nlohmann::json layout() const override {
    return {{"toy", {{"shape", shape_}, {"color", color_.name}, {"size", size_}, {"xy", toy_xy_}, {"yaw", toy_yaw_}}},
            {"bin", {{"xy", bin_xy_}, {"inner_half_width", kBinInner}, {"wall_height", kBinWall}}}};
  }

  nlohmann::json state(const Cell& cell) const override {
    Eigen::Vector3d p = body_state::pos(cell, toy_);
    return {{"toy_pos", {p.x(), p.y(), p.z()}}, {"hand_contacts", body_state::contacts_between(cell, hand_, toy_)}};
  }

 private:
  std::string shape_;
  ToyColor color_{};
  std::array<double, 3> size_{};
  std::array<double, 2> toy_xy_{}, bin_xy_{};
  double toy_yaw_ = 0;
  int toy_ = -1, bin_ = -1, hand_ = -1, table_ = -1, table_geom_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_pick_place() { return std::make_unique<PickPlace>(); }

std::string mjcf_open_box(const std::string& name, double x, double y, double inner, double wall_height, double thickness,
                          const std::string& material) {
  const double o = inner + thickness;
  return fmt::format(
      "    <body name=\"{n}\" pos=\"{x:.4f} {y:.4f} 0\">\n"
      "      <geom name=\"{n}_floor\" type=\"box\" size=\"{o:.4f} {o:.4f} 0.004\" pos=\"0 0 0.004\" material=\"{m}\"/>\n"
      "      <geom name=\"{n}_wall_px\" type=\"box\" size=\"{t:.4f} {o:.4f} {h:.4f}\" pos=\"{w:.4f} 0 {h:.4f}\" material=\"{m}\"/>\n"
      "      <geom name=\"{n}_wall_nx\" type=\"box\" size=\"{t:.4f} {o:.4f} {h:.4f}\" pos=\"{nw:.4f} 0 {h:.4f}\" material=\"{m}\"/>\n"
      "      <geom name=\"{n}_wall_py\" type=\"box\" size=\"{o:.4f} {t:.4f} {h:.4f}\" pos=\"0 {w:.4f} {h:.4f}\" material=\"{m}\"/>\n"
      "      <geom name=\"{n}_wall_ny\" type=\"box\" size=\"{o:.4f} {t:.4f} {h:.4f}\" pos=\"0 {nw:.4f} {h:.4f}\" material=\"{m}\"/>\n"
      "    </body>\n",
      fmt::arg("n", name), fmt::arg("x", x), fmt::arg("y", y), fmt::arg("m", material), fmt::arg("o", o),
      fmt::arg("t", thickness / 2), fmt::arg("h", wall_height / 2), fmt::arg("w", inner + thickness / 2),
      fmt::arg("nw", -(inner + thickness / 2)));
}

}  // namespace dq::sim::internal
