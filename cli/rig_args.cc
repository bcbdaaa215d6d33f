#include "cli/rig_args.h"

#include <fmt/format.h>

#include "calib/check.h"
#include "core/error.h"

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

void apply_safety(const std::optional<hw::SafetySpec>& s, deploy::SafetyConfig* cfg) {
  if (!s) return;
  cfg->box_min = Eigen::Vector3d(s->box_min[0], s->box_min[1], s->box_min[2]);
  cfg->box_max = Eigen::Vector3d(s->box_max[0], s->box_max[1], s->box_max[2]);
}

}  // namespace dq::cli
