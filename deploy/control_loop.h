// deploy: the fixed-rate control loop of `dq deploy` and `dq eval`.
//
// Every tick: capture the cameras; every `replan_every` ticks build the cloud and run the policy,
// adding its chunk to the temporal ensemble; take the ensembled action for this tick; pass the
// TCP target through the safety filter (box, per-tick limits, π/16 rotation sub-steps); send the
// arm path and the hand command; advance the backend one period. Each stage's latency is logged
// per tick; a tick longer than the control period is a missed deadline and is counted. SIGINT /
// SIGTERM (request_stop()) and a watchdog (inference longer than watchdog_s) bring the arm to a
// safe stop. The ensemble, safety filter and latency log are allocated before the first tick.
#pragma once
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "deploy/ensemble.h"
#include "deploy/policy_runner.h"
#include "deploy/safety.h"
#include "hw/backend.h"

namespace dq::deploy {

struct LoopConfig {
  int replan_every = 4;
  EnsembleMode ensemble = EnsembleMode::kNew;
  double act_k = 0.01, hato_tau = 0.5;
  SafetyConfig safety;
  int max_steps = 300;
  double watchdog_s = 10.0;  // inference stall that triggers a safe stop
  bool stop_when_task_over = true;
  uint64_t seed = 233;       // diffusion sampling
};

struct StageStats {
  double median_ms = 0, p99_ms = 0, max_ms = 0;
};

struct LoopReport {
  int steps = 0;
  int replans = 0;
  int missed_deadlines = 0;
  int clipped = 0, rate_limited = 0;
  double period_ms = 0;
  StageStats capture, cloud, inference, command, tick;
  std::string stop_reason;
  std::vector<episode::Phase> phases;
  std::vector<int> codes;  // executed hand code per tick (code / classify schemes; -1 otherwise)
  nlohmann::json to_json() const;
  std::string summary() const;  // a few lines for the terminal
};

// Asks every running loop to stop safely (async-signal-safe: sets a flag).
void request_stop();
void reset_stop_request();
// Installs SIGINT/SIGTERM handlers that call request_stop().
void install_signal_handlers();

// Runs until max_steps, task over (sim), a stop request or the watchdog. If `recorder` is set,
// every tick is appended to it as a frame (images, measured state, sent commands).
LoopReport run_loop(hw::Backend& backend, PolicyRunner& policy, const LoopConfig& cfg, episode::Writer* recorder = nullptr);

}  // namespace dq::deploy
