// dq/sim: one simulated demonstration, end to end — build the task's cell from a seed,
// let the scripted operator drive it through the teleop mapping at the control rate,
// render the cameras, track the task's phases, and hand every frame to a callback (which
// `dq collect` connects to the episode writer).
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "data_formats/episode.h"
#include "sim/cell.h"
#include "sim/operator.h"
#include "sim/task.h"
#include "sim/teleop.h"

namespace dq::sim {

// A task's cell with the object layout of `seed` (random stream (seed, 1)), the arm at home
// and the scene settled — how every demonstration and every evaluation trial starts, so that
// a trial with seed s places the objects exactly where demonstration s found them.
struct TaskCell {
  std::unique_ptr<Task> task;
  std::unique_ptr<Cell> cell;
};
TaskCell make_task_cell(const std::string& task, uint64_t seed, const CellOptions& options);

struct EpisodeConfig {
  std::string task = "pick_place";
  uint64_t seed = 0;
  double control_hz = 10.0;
  double timestep = 0.002;
  int width = 640, height = 480;
  bool wrist_camera = false;
  bool render = true;      // false: no images (fast; for success-rate runs)
  bool allow_egl = true;   // false: ray-cast cameras
  double time_limit = 0;   // 0: the task's own
  std::vector<CameraSpec> cameras;  // empty: the two global D415s (+ wrist if asked)
  HandStyle hand = HandStyle::kScripted;  // the operator's hand (sim/operator.h)
  // Tests: rewrites the operator's teleop input every tick (given the number of phases reached so
  // far) before it is mapped — a deliberately wrong operator. Empty: the operator's own input.
  std::function<void(TeleopInput& in, int phases_reached)> rewrite_input;
};

struct EpisodeResult {
  bool success = false;
  std::string outcome;  // "success" or "failure"
  std::vector<episode::Phase> phases;
  int64_t frames = 0;
  double sim_time = 0;
  std::string reason;   // why it ended / failed
};

using FrameSink = std::function<void(const episode::Frame&, const std::vector<episode::CameraFrame>&)>;

class EpisodeRunner {
 public:
  explicit EpisodeRunner(const EpisodeConfig& cfg);
  ~EpisodeRunner();
  // Episode metadata: task, cameras (real intrinsics + extrinsics), rates, layout, seed.
  episode::Meta meta() const;
  // Runs the demonstration to its end (all phases reached and the operator done, or the
  // time limit); calls sink for each frame.
  EpisodeResult run(const FrameSink& sink);
  episode::Annotations annotations(const EpisodeResult& r) const;

  Cell& cell() { return *cell_; }
  Task& task() { return *task_; }

 private:
  EpisodeConfig cfg_;
  std::unique_ptr<Task> task_;
  std::unique_ptr<Cell> cell_;
  std::unique_ptr<ScriptedOperator> op_;
  TeleopMapper mapper_;
};

}  // namespace dq::sim
