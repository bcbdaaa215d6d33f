// The built-in tasks' mesh and task files (lib/sim/assets), compiled into the program by
// lib/sim/assets/embed.cmake: one accessor per file, named after it.
#pragma once
#include <string>

namespace dq::sim::internal {
const std::string& asset_oven_handle_obj();  // lib/sim/assets/oven_handle.obj (millimetres)
const std::string& asset_pick_place_yaml();  // lib/sim/assets/pick_place.yaml (the task file)
const std::string& asset_toast_bread_yaml();  // lib/sim/assets/toast_bread.yaml
}  // namespace dq::sim::internal
