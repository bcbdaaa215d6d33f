// dq cli: what the commands that drive the robot (collect, deploy, eval, calibrate) take from a rig
// file, --rig rig.yaml (lib/hw/rig.h): the backend, the calibration in use and, for recording, the
// simulated cameras and the control rate. A flag given on the command line wins over the file;
// --rig and --backend together are a usage error.
#pragma once
#include <array>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "deploy/safety.h"
#include "hw/dead_man.h"
#include "hw/rig.h"

namespace dq::cli {

// Reads the rig for `command`. A real rig (backend: real) is refused in one line naming the file
// and the command unless the command can drive it (real_ok: dq deploy, through hw::make_real_backend).
hw::Rig load_drivable_rig(const std::string& path, const std::string& command, bool real_ok = false);

// A calibration folder (dq calibrate solve) as the robot commands use it: its fixed cameras'
// extrinsics by camera name and the citation recordings carry (extra.calibration); both empty for
// an empty path.
struct CalibrationInUse {
  std::map<std::string, std::array<double, 16>> base_T_cam;
  nlohmann::json citation;
};
CalibrationInUse calibration_in_use(const std::string& dir);

// The rig's VR controller port (vr: {port: N}); 0 (any free port) without one. Throws dq::Error
// naming the rig file for a port that is not a number.
int vr_port(const hw::Rig& rig);

// A policy driving a real rig that has a VR controller (vr: {driver: webxr}) runs hold-to-run
// (hw/dead_man.h): the teleop page is served (its URL logged) and enabled() is true only while the
// controller's trigger is held and its stream is fresh — deploy::LoopConfig::enabled holds the arm
// otherwise; a lost stream throws dq::Error("vr", ...), on which the loop stops the arm. Each change
// of state is logged once. enabled() is for the control thread.
class DeadManEnable {
 public:
  explicit DeadManEnable(const hw::Rig& rig);
  bool enabled();
  const hw::XrServer& server() const { return *xr_; }

 private:
  std::unique_ptr<hw::XrServer> xr_;
  std::unique_ptr<hw::XrDeadMan> dm_;
  hw::DeadMan last_ = hw::DeadMan::kWaiting;
};
// The dead-man of `rig` when it has a VR controller, else nullptr.
std::unique_ptr<DeadManEnable> dead_man_of(const hw::Rig& rig);

// The rig's safety box (rig.yaml safety:) into a config with Eigen box_min / box_max — a teleop
// input's (collect; its speed is set by the command); nothing without one.
template <class Config>
void apply_safety(const std::optional<hw::SafetySpec>& s, Config* cfg) {
  if (!s) return;
  cfg->box_min = Eigen::Vector3d(s->box_min[0], s->box_min[1], s->box_min[2]);
  cfg->box_max = Eigen::Vector3d(s->box_max[0], s->box_max[1], s->box_max[2]);
}

// dq deploy / dq eval: the rig's box and its speed limits (m/s, rad/s) into the safety filter's config.
inline void apply_safety(const std::optional<hw::SafetySpec>& s, deploy::SafetyConfig* cfg) {
  if (!s) return;
  cfg->box_min = Eigen::Vector3d(s->box_min[0], s->box_min[1], s->box_min[2]);
  cfg->box_max = Eigen::Vector3d(s->box_max[0], s->box_max[1], s->box_max[2]);
  cfg->max_speed = s->max_speed;
  cfg->max_angular_speed = s->max_angular_speed;
}

// An arm input's frame from the rig (vr / spacemouse: base_R, 9 numbers row by row, validated by
// hw::parse_rig) into the input's config matrix; unchanged without one.
inline void apply_base_R(const hw::DeviceSpec& d, Eigen::Matrix3d* base_R) {
  if (d.base_R.size() == 9) *base_R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(d.base_R.data());
}

}  // namespace dq::cli
