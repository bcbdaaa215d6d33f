// dq/sim: tasks described in YAML — a lab adds a task without C++. A task file lists the
// objects (primitive shapes, open boxes, or mesh files read through assimp; articulated parts
// with hinge or slide joints), their seeded placement ranges, and the phases, each a list of
// conditions from a small vocabulary: object inside a region, joint beyond a value, object
// lifted, hand–object contact, object at rest. The format is specified in docs/TASKS.md; the
// built-in pick_place is written this way (lib/sim/assets/pick_place.yaml).
//
//   auto task = load_task_file("tasks/stack_cup.yaml");   // or: dq collect --task FILE.yaml
//
// Every problem is a dq::Error naming the file and the key (`objects[1].size`, `phases[0].all[2]`):
// unknown keys, values of the wrong type or out of range, references to objects that do not
// exist, and mesh files that are missing or broken.
#pragma once
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "sim/task.h"

namespace dq::sim {

// A task from a YAML file; mesh paths in it are relative to the file's folder.
std::unique_ptr<Task> load_task_file(const std::string& path);
// The same from a parsed document (`where` names it in errors, `base_dir` resolves mesh files).
std::unique_ptr<Task> parse_task_file(const nlohmann::json& doc, const std::string& where, const std::string& base_dir);
// Does `name` name a task file (ends in .yaml or .yml)?
bool is_task_file(const std::string& name);

}  // namespace dq::sim
