// deploy: a picture of one policy rollout (`dq eval --video`), drawn with OpenCV into a PNG.
//
// Top panel: the top view (x-y in the robot's base frame) of the executed TCP path against the
// TCP paths of the demonstrations the policy was trained on, with the task's objects where the
// backend's metadata places them (any entry of meta.extra["layout"] with an "xy"; a bin's
// "inner_half_width" is drawn as its square). Bottom panel: the executed hand code over time
// (LoopReport::codes), with the ticks at which the task's phases were reached.
#pragma once
#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data_formats/episode.h"

namespace dq::deploy {

using PathXY = std::vector<std::array<double, 2>>;

struct TrialPlot {
  std::string title;
  PathXY executed;                  // measured TCP x y (m) per tick
  std::vector<PathXY> demos;        // the demonstrations' TCP x y
  std::string demos_note;           // shown in the legend, e.g. "12 demonstrations" or why none
  nlohmann::json layout;            // the task's objects (meta.extra["layout"]); may be null
  std::vector<int> codes;           // executed hand code per tick, -1: none (raw joints, no action yet)
  int num_codes = 0;                // the scheme's codes (0: the scheme sends raw joints)
  std::vector<episode::Phase> phases;
};

// Writes the two panels to `path` (PNG, atomically). Throws dq::Error naming the file if it
// cannot be written.
void save_trial_plot(const std::filesystem::path& path, const TrialPlot& p);

struct Demonstrations {
  std::vector<PathXY> tcp_xy;  // one path per training episode found
  std::string note;            // where they came from, or why there are none
};

// The TCP paths of the episodes a run was trained on: train_config.json ("data",
// "train_episodes") in `ckpt`, or above it for a checkpoint folder (RUN/checkpoints/epoch_N).
// A relative "data" is tried as given (the training's working directory), then relative to
// the run folder. Never throws for missing data: the note says what was not found.
Demonstrations load_demonstrations(const std::string& ckpt);

}  // namespace dq::deploy
