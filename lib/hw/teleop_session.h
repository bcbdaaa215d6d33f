// dq/hw: recording demonstrations on a rig by teleoperation (the paper's §III-A): each control
// tick the arm input (arm_input.h: the VR controller's pose through XrTeleop, or a SpaceMouse in
// velocity mode, each with its pause clutch) gives the arm's TCP target and the hand input (the
// glove through its operator calibration, or hand tracking retargeted) the hand's joint targets;
// the backend's cameras and state are recorded with those commands, frame by frame, into a
// dataset in the episode format.
//
// Episodes are started and ended by the operator: with the input's buttons (VR: A starts an
// episode, and ends it as a success; B ends it as a failure; SpaceMouse: the right button starts
// and ends as a success) or with keys polled from the caller (the terminal in dq collect).
// "Discard" ends an episode as outcome "aborted" with a note — a recording is never deleted. Per
// frame: the clutch (1 while the arm follows the input, 0 while paused, waiting or stale) and the
// input's held buttons as a bit mask.
//
// Images are matched to the robot's state by time: each frame's state waits one control tick,
// until the images around it have arrived, and is then written with every camera's image whose
// capture stamp is nearest the state's (Backend::capture_nearest, among the last 8 a camera holds).
// The skew (state stamp - image stamp, both on the steady clock; negative for an image taken after
// the state read) is recorded per frame and camera (lowdim image_age_ms) and summarised per episode
// in annotations.json extra.camera_to_state_ms {median, min, max} over all cameras. A backend
// without image stamps (sim) gives the images captured just before the state read, unmatched.
// Each camera's rate during the episode (frames delivered per second) is extra.camera_hz, and the
// status line shows the rates live.
//
// Faults: a control tick that does not come within TeleopOptions::heartbeat_s (the loop blocked,
// e.g. in a frame's write to a stalled disk: the heartbeat's thread stops the arm at once, hw/heartbeat.h),
// a VR stream lost for XrTeleopConfig::lost_s, a SpaceMouse unplugged or its daemon gone,
// a glove that vanishes, a camera whose image nearest a state is older than its limit
// (Backend::image_age_limits: a camera that stopped streaming), or a device error
// from the backend stop the arm (Backend::safe_stop), close the episode being recorded as
// "aborted" with the reason in its notes (every frame written so far is kept — the writer commits
// each frame — and the one waiting for its images is written with those the cameras still give),
// and end the session with that reason (TeleopReport::error).
#pragma once
#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "hw/arm_input.h"
#include "hw/backend.h"
#include "hw/heartbeat.h"

namespace dq::hw {

enum class TeleopKey { kNone, kStart, kSuccess, kFailure, kDiscard, kQuit };

// The hand's joint targets each tick: true and `q` set when a new reading arrived (the last
// targets are kept otherwise). Throws dq::Error when the input device is gone.
using HandInput = std::function<bool(const XrFrame* latest_xr, std::array<double, episode::kHandDof>* q)>;

struct TeleopOptions {
  std::string task;
  std::string operator_name = "operator";
  std::string out;         // dataset folder (created; numbering continues)
  int episodes = 0;        // stop after this many recorded episodes (0: until quit)
  double max_episode_s = 300;  // an episode running this long ends as a failure
  double max_session_s = 0;    // 0: no limit (tests)
  std::function<TeleopKey()> keys;                  // polled each tick (may be empty)
  // Polled at the start of every tick (may be empty): true (a SIGINT / SIGTERM in dq collect) stops
  // the arm, writes the frame waiting for its images, closes the episode being recorded as
  // "aborted" (a valid episode: every frame so far is kept) and ends the session with stop
  // "stop requested (signal)" — not an error.
  std::function<bool()> stop_requested;
  std::function<void(const std::string&)> status;   // a status line about once a second (may be empty)
  double heartbeat_s = kDefaultHeartbeatS;  // longest tick before the arm is stopped (<= 0: off)
  nlohmann::json extra;    // added to each episode's meta.json extra (rig, calibration, ...)
};

struct TeleopReport {
  int recorded = 0, succeeded = 0, failed = 0, aborted = 0;
  std::vector<std::string> episodes;  // names, in order
  int64_t ticks = 0, missed_deadlines = 0;
  std::string stop;   // why the session ended: "episodes", "quit", "time limit", or the error
  std::string error;  // non-empty when a fault ended it
};

TeleopReport run_teleop_session(Backend& backend, ArmInput& arm, const HandInput& hand, const TeleopOptions& opt);

}  // namespace dq::hw
