// dq/sim: manipulation tasks modelled on the paper's Fig. 4. Each task samples its object
// placement from a seed, contributes its objects to the cell's MJCF, has a time limit, and
// detects the success of each of its phases automatically from the simulated state.
#pragma once
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/rng.h"
#include "sim/cell.h"

namespace dq::sim {

class Task {
 public:
  virtual ~Task() = default;
  virtual std::string name() const = 0;
  virtual std::string description() const = 0;
  virtual std::vector<std::string> phases() const = 0;  // in the order they must happen
  virtual double time_limit() const = 0;                 // seconds of simulated time

  // Samples the layout from rng and returns the task's MJCF fragment.
  virtual SceneSpec build(Rng& rng) = 0;
  // Looks up the task's bodies/joints in the compiled cell (call once after building it).
  virtual void bind(const Cell& cell) = 0;
  // Does the state satisfy phase i's success condition right now? (No ordering, no dwell:
  // PhaseTracker adds those.)
  virtual bool phase_condition(int i, const Cell& cell) const = 0;
  // The sampled layout, for the episode's metadata.
  virtual nlohmann::json layout() const = 0;
  // Hand-object contact and similar facts for logs and tests.
  virtual nlohmann::json state(const Cell& cell) const { return nlohmann::json::object(); }

  // Which scripted operator demonstrates the task in sim, and the bodies it acts on (role ->
  // body name, e.g. object -> toy, container -> bin). A built-in task: its own name's script.
  struct Script {
    std::string name;
    std::map<std::string, std::string> roles;
  };
  virtual Script script() const { return {name(), {}}; }
};

std::vector<std::string> task_names();
// A built-in task by name, or a task file (a name ending in .yaml/.yml: sim/task_file.h).
// Throws dq::UsageError for an unknown name (listing the known ones).
std::unique_ptr<Task> make_task(const std::string& name);

// Phases are reached in order; phase i counts once its condition has held for `dwell`
// consecutive updates after phase i-1 was reached. Once reached, a phase stays reached.
class PhaseTracker {
 public:
  PhaseTracker(const Task& task, int dwell = 3);
  // Evaluates the next pending phase on the state; `frame` is recorded when it is reached.
  void update(const Cell& cell, int64_t frame);
  int reached() const { return reached_; }  // number of phases reached
  bool all_reached() const { return reached_ == static_cast<int>(names_.size()); }
  const std::vector<std::string>& names() const { return names_; }
  const std::vector<int64_t>& frames() const { return frames_; }

 private:
  const Task& task_;
  int dwell_, reached_ = 0, streak_ = 0;
  std::vector<std::string> names_;
  std::vector<int64_t> frames_;
};

// Geometry helpers shared by the tasks and the scripted operator.
namespace body_state {
Eigen::Vector3d pos(const Cell& c, int body);
Eigen::Quaterniond quat(const Cell& c, int body);
// Number of contacts between any geom of body subtree `a` (incl. descendants) and geoms of `b`.
int contacts_between(const Cell& c, int body_a_root, int body_b, bool a_subtree = true);
// Some contact between geom `geom` and a geom of body `body` (not its descendants).
bool touching(const Cell& c, int geom, int body);
// The heading of a body's x axis in the base frame (rad, about +z).
double yaw(const Cell& c, int body);
}  // namespace body_state

}  // namespace dq::sim
