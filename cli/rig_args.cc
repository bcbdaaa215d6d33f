#include "cli/rig_args.h"

#include <fmt/format.h>

#include "calib/check.h"
#include "core/error.h"
#include "core/log.h"

namespace dq::cli {

hw::Rig load_drivable_rig(const std::string& path, const std::string& command, bool real_ok) {
  hw::Rig rig = hw::load_rig(path);
  if (rig.backend == "real" && !real_ok)
    throw Error(path, fmt::format("backend 'real': {} works in simulation only in this build (dq collect, dq deploy "
                                  "and dq eval drive the real rig)",
                                  command));
  return rig;
}

CalibrationInUse calibration_in_use(const std::string& dir) {
  CalibrationInUse c;
  if (dir.empty()) return c;
  const calib::Calibration cal = calib::load_calibration(dir);
  c.base_T_cam = calib::fixed_extrinsics(cal);
  c.citation = calib::citation(cal);
  return c;
}

int vr_port(const hw::Rig& rig) {
  int port = 0;
  if (rig.vr && !rig.vr->port.empty() && std::sscanf(rig.vr->port.c_str(), "%d", &port) != 1)
    throw Error(rig.path, fmt::format("vr: port '{}' is not a number", rig.vr->port));
  return port;
}

DeadManEnable::DeadManEnable(const hw::Rig& rig) {
  hw::XrServerOptions xo;
  xo.port = vr_port(rig);
  xo.hosts = rig.vr->hosts;
  xr_ = std::make_unique<hw::XrServer>(xo);
  dm_ = std::make_unique<hw::XrDeadMan>(*xr_);
  log::info("controller page on {} (127.0.0.1 only): on the Quest, adb reverse tcp:{} tcp:{}, then open the pairing "
            "URL above (or that page, and enter the code)",
            xr_->url(), xr_->port(), xr_->port());
  log::info("hold-to-run: the arm moves only while the controller's trigger is held; letting go holds it, a controller "
            "stream lost for {:.1f} s stops the run",
            dm_->config().lost_s);
}

bool DeadManEnable::enabled() {
  const hw::DeadMan s = dm_->state();
  if (s != last_) {
    if (s == hw::DeadMan::kLost)
      throw Error("vr", fmt::format("the controller stream was lost (no frame for {:.1f} s): the arm was stopped",
                                    dm_->config().lost_s));
    log::info("{}: {}", hw::dead_man_name(s), s == hw::DeadMan::kHeld ? "the arm runs" : "the arm holds");
    last_ = s;
  }
  return s == hw::DeadMan::kHeld;
}

std::unique_ptr<DeadManEnable> dead_man_of(const hw::Rig& rig) {
  if (!rig.vr) return nullptr;
  if (rig.vr->driver != "webxr") throw Error(rig.path, fmt::format("vr: driver '{}': webxr is the one this build has", rig.vr->driver));
  return std::make_unique<DeadManEnable>(rig);
}

}  // namespace dq::cli
