// dq/hw: a hold-to-run enable (dead-man) for a policy driving the arm, from the VR controller: the
// arm may move only while the operator holds the controller's trigger and its stream is fresh.
//
//   no frame yet                      kWaiting   the arm holds (the operator has not connected)
//   trigger held, frame < stale_s old kHeld      the arm may move
//   trigger released                  kReleased  the arm holds
//   newest frame >= stale_s old       kStale     the arm holds (a hiccup of the stream or the headset)
//   newest frame >= lost_s old        kLost      the caller stops the arm and ends the run
//
// A release, however short, holds the arm (deploy::LoopConfig::enabled: the policy replans from the
// tick it is held again). Unlike a pause key on a terminal, which reports presses and not releases,
// letting go of the controller — or dropping it, or the headset losing tracking — stops the motion.
// XrDeadMan::state() is for one thread (the control loop): it reads the server's newest frame into
// a frame of its own, which allocates nothing once it has held one frame.
#pragma once
#include "hw/xr_server.h"

namespace dq::hw {

struct DeadManConfig {
  int button = 0;        // xr-standard trigger (the squeeze is the teleop clutch)
  double stale_s = 0.1;  // s
  double lost_s = 0.5;   // s
};

enum class DeadMan { kWaiting, kHeld, kReleased, kStale, kLost };
const char* dead_man_name(DeadMan s);

// The rule above for the newest frame (nullptr before the first) received `age_s` seconds ago.
DeadMan dead_man_state(const DeadManConfig& cfg, const XrFrame* newest, double age_s);

class XrDeadMan {
 public:
  explicit XrDeadMan(const XrServer& xr, const DeadManConfig& cfg = {}) : xr_(xr), cfg_(cfg) {}
  DeadMan state();  // now, from the server's newest frame
  const DeadManConfig& config() const { return cfg_; }

 private:
  const XrServer& xr_;
  DeadManConfig cfg_;
  XrFrame frame_;  // reused: copying into its vectors' capacity allocates nothing
};

}  // namespace dq::hw
