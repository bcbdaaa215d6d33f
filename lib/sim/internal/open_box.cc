// An open box on the table (pick_place's bin, pour's bowl, a task file's open_box).
#include <fmt/format.h>

#include "sim/internal/tasks.h"

namespace dq::sim::internal {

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
