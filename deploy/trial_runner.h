// deploy: the trials of an evaluation protocol (`dq eval`). plan_trials() settles once, before any
// trial, what each policy of the protocol runs with (camera resolution, DDIM steps, the inputs of
// its trial plots), refusing bad values in one line; run_trial() runs one trial — the policy in
// closed loop from the trial's placement on the simulated cell (or on a real rig, where the
// operator scores each phase) — optionally recorded as an episode, filmed and plotted, and returns
// its TrialResult (protocol.h), which the caller writes.
#pragma once
#include <array>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "deploy/camera_check.h"
#include "deploy/protocol.h"
#include "deploy/safety.h"
#include "deploy/trial_plot.h"
#include "exports/video.h"
#include "hw/rig.h"

namespace dq::deploy {

// What one policy of the protocol runs with (checked once, not per trial).
struct TrialPlan {
  Resolution res;
  int inference_steps = 0;  // 0: the trained config's
  int steps_used = 0;       // the DDIM steps that gives (as the trial JSONs record them)
  int num_codes = 0;        // code / classify schemes: the codes (for the plot); 0 for raw joints
  Demonstrations demos;     // with video: the training episodes' TCP paths, for the plot
};

// width / height: 0 for each policy's training resolution; inference_steps: -1 for the protocol's
// (else the trained value). Throws dq::UsageError for a bad option and dq::Error(protocol_path,
// ...) for a bad protocol value.
std::vector<TrialPlan> plan_trials(const Protocol& p, const std::string& protocol_path, int width, int height,
                                   int inference_steps, bool video);

// Everything a trial needs besides the protocol, its policy and its plan.
struct TrialSetup {
  std::string protocol_path;  // named in recordings and errors
  std::string out;            // the evaluation folder (videos/ go under it)
  std::string record;         // a dataset folder to record each trial into, one dataset per policy ("": none)
  bool video = false;         // a video and a top-view plot per trial under out/videos/<policy>/
  exports::VideoCodec video_codec = exports::VideoCodec::h264;
  bool no_egl = false;        // sim: render without EGL
  std::optional<hw::Rig> real_rig;  // trials on this rig (backend: real) instead of the simulated cell
  std::map<std::string, std::array<double, 16>> base_T_cam;  // the calibration in use (by camera name)
  nlohmann::json calibration;                                // its citation in recordings
  SafetyConfig safety;                  // the rig's box and speed limits, else the defaults
  std::function<bool()> arm_enabled;    // a rig's hold-to-run trigger (empty: always)
  // A real rig: asks the operator whether the phase was reached (throws when the input ended).
  std::function<bool(const std::string& question)> operator_scores;
};

TrialResult run_trial(const TrialSetup& s, const Protocol& p, const PolicyEntry& pol, const TrialPlan& plan, int trial,
                      bool warn_cameras);

// `path` relative to the evaluation folder (the links in results.md and the trial JSONs' paths).
std::string relative_to_eval(const std::string& out, const std::filesystem::path& path);

}  // namespace dq::deploy
