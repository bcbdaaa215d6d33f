// deploy: the fixed-rate control loop of `dq deploy` and `dq eval`.
//
// Every tick: capture the cameras and check each image's age (a backend that stamps its images —
// a rig — gives each camera's limit, Backend::image_age_limits: an older image, a camera that
// stopped streaming, stops the arm and throws dq::Error("camera <name>", its age and the limit));
// every `replan_every` ticks build the cloud and run the policy,
// adding its chunk to the temporal ensemble; take the ensembled action for this tick; pass the
// TCP target through the safety filter (box, speed limits in m/s and rad/s turned into per-tick
// limits at the backend's control rate, π/16 rotation sub-steps); send the
// arm path and the hand command; advance the backend one period. Each stage's latency is logged
// per tick; a tick longer than the control period is a missed deadline and is counted. SIGINT /
// SIGTERM (request_stop()), a watchdog (inference longer than watchdog_s) and the control thread's
// heartbeat (hw/heartbeat.h: no tick for heartbeat_s — the thread blocked elsewhere, e.g. on a
// full recorder ring over a stalled disk) bring the arm to a safe stop.
//
// Inference modes (LoopConfig::inference):
//   sync   the policy runs on the control thread at its replan ticks; the tick waits for it.
//          Deterministic; right for scripted simulation (`dq eval`), where the simulated clock
//          stands still during inference.
//   async  a dedicated inference thread, started before the first tick, runs the policy. At a
//          replan tick the control thread builds the observation's cloud and copies it into a
//          preallocated input slot (a newer observation replaces one not yet started); the
//          thread hands its chunk back through a preallocated double buffer, which the control
//          thread polls without blocking. A chunk from the observation of tick t taken at tick
//          t+d enters the ensemble with its first d steps dropped (its step d is used at t+d);
//          d is reported, and a chunk with d >= horizon is stale and discarded (counted).
//          Right for a robot that does not wait (real hardware, or sim with realtime pacing).
//
// Allocation: everything is sized before the first tick (frames, observation buffers, ensemble,
// safety filter, command path, latency log, robot state). After the first tick the control
// thread allocates nothing per tick, except in sync mode inside the policy call on replan
// ticks (the network allocates; it is not this module's code). In async mode the policy's
// allocations happen on the inference thread. The recorder (if any) gets each tick's frame
// copied into a preallocated ring of slots; its own thread appends them to the episode::Writer
// (PNG encoding allocates there); a full ring makes the tick wait (counted, never dropped).
// tests/deploy/alloc_test.cc checks this with counting allocators.
#pragma once
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "deploy/action_source.h"
#include "deploy/ensemble.h"
#include "deploy/policy_runner.h"
#include "deploy/safety.h"
#include "hw/backend.h"
#include "hw/heartbeat.h"

namespace dq::deploy {

enum class InferenceMode { kSync, kAsync };
InferenceMode parse_inference_mode(const std::string& s);  // "sync" | "async"; throws dq::UsageError
const char* to_string(InferenceMode m);

struct LoopConfig {
  InferenceMode inference = InferenceMode::kSync;
  int replan_every = 4;
  EnsembleMode ensemble = EnsembleMode::kNew;
  double act_k = 0.01, hato_tau = 0.5;
  SafetyConfig safety;
  int max_steps = 300;
  double watchdog_s = 10.0;  // inference stall that triggers a safe stop
  // A tick that takes longer than this (outside sync inference, which watchdog_s bounds) stops the
  // arm from the heartbeat's thread; the loop ends when the control thread runs again. <= 0: off.
  double heartbeat_s = hw::kDefaultHeartbeatS;
  bool stop_when_task_over = true;
  uint64_t seed = 233;       // diffusion sampling
  // Observer: called on the control thread at the start of every tick (before the stop checks
  // and the capture) with the tick index. Tests and benchmarks use it; it must not allocate if
  // the loop is to stay allocation-free.
  std::function<void(int tick)> on_tick;
  // Fault injection: called right before every policy call, on the thread that makes it (the
  // control thread in sync mode, the inference thread in async mode). Tests stall inference here.
  std::function<void()> before_inference;
  // Enable input (e.g. a pause key): polled on the control thread at every tick; empty = always
  // enabled. While it returns false the arm holds (an empty path; the hand keeps its command), the
  // policy is not called, chunks computed before the pause are dropped, and recorded frames have
  // clutch 0. When it returns true again the safety filter restarts from the measured TCP and the
  // policy replans at once, from the observation of that tick. Paused ticks count toward max_steps.
  std::function<bool()> enabled;
};

struct StageStats {
  double median_ms = 0, p99_ms = 0, max_ms = 0;
};

// Median and maximum of a per-observation count (cloud points, voxels).
struct CountStats {
  int64_t median = 0, max = 0;
};

// Why a loop ended (a failure throws instead).
enum class StopReason { kMaxSteps, kTaskOver, kSignal, kWatchdog, kHeartbeat };

struct LoopReport {
  int steps = 0;
  int replans = 0;           // chunks the policy computed (and that entered the ensemble or were stale)
  InferenceMode inference_mode = InferenceMode::kSync;
  int observations = 0;      // observations handed to the policy (async: posted; sync: = replans)
  int stale_chunks = 0;      // async: chunks delivered >= horizon ticks late (discarded)
  int superseded_chunks = 0; // async: chunks replaced by a newer one before the loop took them
  int inference_in_flight_at_end = 0;  // async: a chunk still being computed when the loop ended
  int unused_at_end = 0;     // async: computed chunks the loop ended before taking
  int recorder_waits = 0;    // ticks that waited for a free recorder slot (writer behind)
  int paused_ticks = 0, pauses = 0;  // ticks with LoopConfig::enabled false, and how many pauses
  StageStats delay_ticks;    // async: ticks between a chunk's observation and its use (sync: 0); in ticks, not ms
  int missed_deadlines = 0;
  int clipped = 0, rate_limited = 0;
  double period_ms = 0;
  StageStats capture, cloud, inference, command, record, tick;  // record: the hand-off to the recorder (in the tick)
  // The clouds the policy saw, per observation: points after the workspace crop (all cameras
  // merged) and the voxels they became (the encoder's input size).
  CountStats points, voxels;
  StopReason stop = StopReason::kMaxSteps;
  double watchdog_s = 0;          // the watchdog's limit (for the stop reason's text)
  double heartbeat_s = 0, stalled_s = 0;  // the heartbeat's limit, and how long the control thread was silent
  std::string stop_reason() const;  // "max steps", "task over", "stop requested (signal)", "watchdog: ...", "heartbeat: ..."
  std::vector<episode::Phase> phases;
  std::vector<int> codes;  // executed hand code per tick (code / classify schemes; -1 otherwise)
  nlohmann::json to_json() const;
  std::string summary() const;  // a few lines for the terminal
};

// Asks every running loop to stop safely (async-signal-safe: sets a flag).
void request_stop();
void reset_stop_request();
bool stop_requested();  // whether request_stop() (or a signal) asked since the last reset
// Installs SIGINT/SIGTERM handlers that call request_stop().
void install_signal_handlers();

// Runs until max_steps, task over (sim), a stop request, the watchdog or the heartbeat. If `recorder` is set,
// every tick is appended to it as a frame (images, measured state, sent commands).
LoopReport run_loop(hw::Backend& backend, ActionSource& policy, const LoopConfig& cfg, episode::Writer* recorder = nullptr);

}  // namespace dq::deploy
