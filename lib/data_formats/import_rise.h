// data_formats: import a dataset recorded in the public RISE real-world layout.
//
// RISE layout (read from rise-policy/RISE dataset/realworld.py and dataset/projector.py):
//   <root>/[train|val|all/]<demo>/metadata.json      {"finish_time": <ms>, ...}
//   <root>/.../<demo>/timestamp.txt                  first line: the calibration's timestamp
//   <root>/.../<demo>/cam_<serial>/color/<ms>.png, depth/<ms>.png (16-bit)
//   <root>/.../<demo>/[cam_<serial>/]tcp/<ms>.npy    >= 7 values: x y z qw qx qy qz (base frame)
//   <root>/.../<demo>/[cam_<serial>/]gripper_command/<ms>.npy   [width command 0..1000, ...]
//   <root>/calib/<timestamp>/extrinsics.npy          pickled dict serial -> 4x4 camera<-marker
//   <root>/calib/<timestamp>/tcp.npy                 TCP pose during calibration
//   <root>/calib/<timestamp>/intrinsics.npy          optional: pickled dict serial -> 3x3|3x4
// Camera-from-base for a global camera c (RISE's "cam_to_base"):
//   T_c_base = E[c] · E[inhand]^-1 · T_inhandcam_tcp · T_base_tcpcalib^-1
// and dq stores base_T_cam = T_c_base^-1. The pickles are read by dq::pickle (nothing executed).
#pragma once
#include <array>
#include <filesystem>
#include <map>
#include <string>

namespace dq::episode {

struct RiseImportOptions {
  std::string task = "rise_import";
  std::string inhand_serial = "043322070878";  // RISE's INHAND_CAM
  // RISE's INHAND_CAM_TCP (in-hand camera to TCP), row-major 4x4.
  std::array<double, 16> inhand_cam_tcp = {0, -1, 0, 0, 1, 0, 0, 0.077, 0, 0, 1, 0.2665, 0, 0, 0, 1};
  // serial -> fx, fy, cx, cy; overrides calib intrinsics.npy. RISE itself hard-codes these.
  std::map<std::string, std::array<double, 4>> intrinsics;
  // serial -> metres per depth unit; default 0.001, or 0.00025 for serials starting with 'f'
  // (RISE's rule for its L515 cameras).
  std::map<std::string, double> depth_scale;
  double sync_tolerance_ms = 40;  // match other cameras' frames to the first camera's
  double control_rate_hz = 10;
  std::string split = "";  // "", "train", "val", "all": which sub-folder(s) to import
};

struct RiseImportReport {
  int episodes = 0;
  int64_t frames = 0;
  int64_t unmatched_images = 0;  // camera frames with no partner within the tolerance
};

// Imports every demo under `root` into the new dataset directory `out` (must not exist or be
// empty). Throws dq::Error naming the offending file on any inconsistency.
RiseImportReport import_rise(const std::filesystem::path& root, const std::filesystem::path& out,
                             const RiseImportOptions& opt);

}  // namespace dq::episode
