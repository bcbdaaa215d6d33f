// deploy: the offline replay evaluation behind `dq deploy --replay` — a recorded episode's
// observations fed to the policy every `replan` frames, each chunk's first `replan` actions
// compared with the targets the run was trained on (policy/codec.h's action target: the command
// of frame f + h, or the pose measured at f + 1 + h), and the hand with the episode's hand action
// (or its gripper action), and the executed code with the episode's re-indexed label when that
// label came from the run's own quantizer. Each episode starts from the same sampling seed, so its
// numbers do not depend on the other episodes replayed with it.
#pragma once
#include <cstdint>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "data_formats/episode.h"
#include "deploy/policy_runner.h"

namespace dq::deploy {

// One episode replayed through the policy: sums over the compared actions.
struct ReplayStats {
  std::string episode;
  int64_t n = 0, n_code = 0, code_ok = 0, n_hand = 0, n_grip = 0;
  double pos = 0, rot = 0, hand = 0, grip = 0;  // metres, radians, radians, metres (sums)
  int64_t other_labels = 0;           // episodes whose code labels come from another quantizer
  void add(const ReplayStats& o) {
    n += o.n, n_code += o.n_code, code_ok += o.code_ok, other_labels += o.other_labels;
    n_hand += o.n_hand, n_grip += o.n_grip;
    pos += o.pos, rot += o.rot, hand += o.hand, grip += o.grip;
  }
  double pos_mm() const { return n ? 1000 * pos / n : 0; }
  double rot_deg() const { return n ? rot / n * 180 / M_PI : 0; }
  double hand_rad() const { return n_hand ? hand / n_hand : 0; }
  double grip_mm() const { return n_grip ? 1000 * grip / n_grip : 0; }
  double code_acc() const { return n_code ? static_cast<double>(code_ok) / n_code : 0; }
  // The means above as the report's fields (the names scripts and tests read).
  void fill(nlohmann::json& j) const;
};

// Replays one episode (with at least one frame); on_prediction (may be empty) after each chunk.
ReplayStats replay_episode(const episode::Episode& ep, int replan, uint64_t seed, PolicyRunner& runner,
                           const std::function<void()>& on_prediction = {});

}  // namespace dq::deploy
