// Task implementations (one file each); public interface in sim/task.h.
#pragma once
#include <memory>

#include "sim/task.h"

namespace dq::sim::internal {
std::unique_ptr<Task> make_pick_place();
std::unique_ptr<Task> make_open_jar();
std::unique_ptr<Task> make_open_oven();
std::unique_ptr<Task> make_pour();
}  // namespace dq::sim::internal
