// data_formats: import a dataset recorded in the public RISE real-world layout, reading it the
// way RISE's own training code does (rise-policy/RISE dataset/realworld.py, projector.py,
// constants.py).
//
// RISE layout:
//   <root>/{train,val,all}/<demo>/metadata.json        {"finish_time": <ms>, ...}
//   <root>/.../<demo>/timestamp.txt                    first line (trailing blanks stripped):
//                                                      the calibration's timestamp
//   <root>/.../<demo>/cam_<serial>/color/<ms>.png, depth/<ms>.png (16-bit, same size)
//   <root>/.../<demo>/cam_<serial>/tcp/<ms>.npy        >= 7 values: x y z qw qx qy qz (base frame)
//   <root>/.../<demo>/cam_<serial>/gripper_command/<ms>.npy   [command 0..1000, ...]
//   <root>/calib/<timestamp>/extrinsics.npy            pickled dict serial -> 4x4 camera<-marker
//   <root>/calib/<timestamp>/tcp.npy                   TCP pose during calibration
//   <root>/calib/<timestamp>/intrinsics.npy            optional: pickled dict serial -> 3x3|3x4
//
// What RISE does, and so dq:
// - The time base, the TCP and the gripper streams are the *reference camera's*: its color/
//   frames up to metadata finish_time, and the tcp/ and gripper_command/ files of its folder.
//   RISE's reference is its observation camera (cam_ids, default 750612070851).
// - Camera-from-base for a global camera c (RISE's cam_to_base):
//     T_c_base = E[c] · E[inhand]^-1 · T_inhandcam_tcp · T_base_tcpcalib^-1,
//   and dq stores base_T_cam = T_c_base^-1.
// - The arm action of frame i is the TCP pose measured at frame i+1 (the last frame repeats its
//   own); the gripper action of frame i is gripper_command[i+1] / 1000 · 0.095 m, written to
//   derived/action_gripper.npy aligned with action_tcp.
// - Depth units: 1/1000 m, or 1/4000 m when the serial contains an 'f' (RISE's L515 rule).
// The pickles are read by dq::pickle (nothing executed).
#pragma once
#include <array>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace dq::episode {

// RISE's observation camera (RealWorldDataset cam_ids default) and in-hand calibration camera.
inline constexpr const char* kRiseObservationCamera = "750612070851";
inline constexpr const char* kRiseInhandCamera = "043322070878";
// The gripper command's decoding (realworld.py decode_gripper_width): metres = command / 1000 · 0.095.
inline constexpr double kRiseGripperMetresPerCommand = 0.095 / 1000.0;

struct RiseImportOptions {
  std::string task = "rise_import";
  std::string inhand_serial = kRiseInhandCamera;
  // RISE's INHAND_CAM_TCP (in-hand camera to TCP), row-major 4x4.
  std::array<double, 16> inhand_cam_tcp = {0, -1, 0, 0, 1, 0, 0, 0.077, 0, 0, 1, 0.2665, 0, 0, 0, 1};
  // Cameras to import, the first being the reference (time base, TCP and gripper streams).
  // Empty: every calibrated global camera, RISE's observation camera first when present.
  std::vector<std::string> cameras;
  std::vector<std::string> skip_cameras;  // left out of the default set
  // serial -> fx, fy, cx, cy; wins over calib intrinsics.npy, which wins over RISE's built-in
  // constants (known for RISE's two cameras only).
  std::map<std::string, std::array<double, 4>> intrinsics;
  // serial -> metres per depth unit; default RISE's rule (above).
  std::map<std::string, double> depth_scale;
  double sync_tolerance_ms = 40;  // match other cameras' frames to the reference camera's
  double control_rate_hz = 10;
  // Which of RISE's folders: "train" (RISE's default), "val", "all", or "every" (train and val,
  // plus demos only in all/, each once; writes splits/rise.json with RISE's train/val parts).
  // A root holding demos directly (no such folders) is imported whole whatever the split.
  std::string split = "train";
};

struct RiseImportReport {
  int episodes = 0;
  int64_t frames = 0;
  int64_t unmatched_images = 0;  // camera frames with no partner within the tolerance
  std::string split_file;        // splits/rise.json when written
  std::vector<std::string> warnings;  // each once, in order
};

// RISE's built-in intrinsics (dataset/constants.py) for `serial`: fx, fy, cx, cy; false if none.
bool rise_builtin_intrinsics(const std::string& serial, std::array<double, 4>* out);
// RISE's depth unit for a camera serial, in metres.
double rise_depth_scale(const std::string& serial);

// Imports the demos of `opt.split` under `root` into the new dataset directory `out` (must not
// exist or be empty). Throws dq::Error naming the offending file on any inconsistency.
RiseImportReport import_rise(const std::filesystem::path& root, const std::filesystem::path& out,
                             const RiseImportOptions& opt);

}  // namespace dq::episode
