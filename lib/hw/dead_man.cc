// The controller's hold-to-run enable (dead_man.h).
#include "hw/dead_man.h"

namespace dq::hw {

const char* dead_man_name(DeadMan s) {
  switch (s) {
    case DeadMan::kWaiting: return "waiting for the controller";
    case DeadMan::kHeld: return "trigger held";
    case DeadMan::kReleased: return "trigger released";
    case DeadMan::kStale: return "controller stream stale";
    case DeadMan::kLost: return "controller stream lost";
  }
  return "?";
}

DeadMan dead_man_state(const DeadManConfig& cfg, const XrFrame* newest, double age_s) {
  if (!newest) return DeadMan::kWaiting;
  if (age_s >= cfg.lost_s) return DeadMan::kLost;
  if (age_s >= cfg.stale_s) return DeadMan::kStale;
  return newest->button(cfg.button) ? DeadMan::kHeld : DeadMan::kReleased;
}

DeadMan XrDeadMan::state() {
  double at = 0;
  if (!xr_.latest(&frame_, &at)) return dead_man_state(cfg_, nullptr, 0);
  return dead_man_state(cfg_, &frame_, xr_clock_s() - at);
}

}  // namespace dq::hw
