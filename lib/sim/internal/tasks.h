// Task implementations (one file each; pick_place is a task file, assets/pick_place.yaml);
// public interface in sim/task.h.
#pragma once
#include <memory>
#include <string>

#include "sim/task.h"

namespace dq::sim::internal {
// A static open box on the table (a bin, a bowl): floor and four walls, body `name` at (x, y),
// geoms <name>_floor and <name>_wall_{px,nx,py,ny}; `inner` is the inside's half width.
std::string mjcf_open_box(const std::string& name, double x, double y, double inner, double wall_height, double thickness,
                          const std::string& material);

std::unique_ptr<Task> make_open_jar();
std::unique_ptr<Task> make_open_oven();
std::unique_ptr<Task> make_pour();
}  // namespace dq::sim::internal
