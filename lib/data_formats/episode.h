// data_formats: the ONE episode format every dq stage reads and writes (spec: EPISODE.md).
//
// An episode is a directory:
//   meta.json          schema version, task, robot/hand/cameras (intrinsics, extrinsics,
//                      depth scale, serial), control rate, operator, the low-dim record
//                      layout; written atomically when the episode is created, never changed
//   lowdim.bin         append-only fixed-size little-endian records, one per frame, each with
//                      magic, sequence number, timestamp and CRC-32; the commit point of a frame
//   cameras/<cam>/color/<seq>.png, cameras/<cam>/depth/<seq>.png (16-bit, depth units)
//                      written temp-then-rename BEFORE the frame's record is appended
//   annotations.json   outcome, phases, notes; written atomically when the writer closes
//   recovery.json      written by `dq data recover`: what was lost and which records to skip
//   derived/<name>.*   data derived by later stages, each with <name>.json provenance
// A dataset is a directory of episode directories (ep_000000, ...) plus index.json.
#pragma once
#include "core/fs.h"
#include <array>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

namespace dq::episode {

namespace stdfs = std::filesystem;

// 2: lowdim records carry image_age_ms per camera (EPISODE.md); version-1 episodes read as before.
inline constexpr int kSchemaVersion = 2;
inline constexpr int kHandDof = 6;
inline constexpr int kMaxCameras = 32;  // cam_mask has a bit per camera

// ROHand joint order (the hand's own register order), used for every hand array.
inline constexpr std::array<const char*, kHandDof> kHandJointNames = {
    "thumb_flexion", "index", "middle", "ring", "little", "thumb_rotation"};

struct CameraInfo {
  std::string name;    // directory name under cameras/, e.g. "global_left"
  std::string serial;  // device serial ("sim-0" in simulation)
  std::string model;   // "D415", "D435", "mujoco", ...
  int width = 0, height = 0;
  // Pinhole intrinsics, row-major 3x3 [fx 0 cx; 0 fy cy; 0 0 1], in pixels.
  std::array<double, 9> K{};
  std::vector<double> distortion;  // OpenCV plumb-bob (k1 k2 p1 p2 k3); empty = none
  double depth_scale = 0.001;      // metres per depth unit (RealSense: 0.001 = mm)
  // Row-major 4x4 rigid transform taking points in the camera's optical frame
  // (x right, y down, z forward) to the robot base frame.
  std::array<double, 16> base_T_cam{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  bool has_color = true, has_depth = true;
};

struct Meta {
  int schema_version = kSchemaVersion;
  std::string task;
  std::string operator_name;   // person or "scripted"
  std::string source = "real"; // "real", "sim", "import-rise"
  std::string robot = "flexiv_rizon4";
  std::string hand = "rohand";
  int arm_dof = 7;
  double control_rate_hz = 10.0;
  double start_time_unix = 0;  // wall clock at frame t = 0 (seconds since epoch)
  std::vector<CameraInfo> cameras;
  std::string notes;
  nlohmann::json extra = nlohmann::json::object();  // robot/hand/task details, seeds, ...
  // Filled by the library: dq version that wrote it, creation time.
  std::string dq_version, created_utc;
};

// One timestep of low-dimensional data. Units: metres, radians, seconds.
struct Frame {
  int64_t seq = 0;  // frame number within the episode (0, 1, 2, ...)
  double t = 0;     // seconds since Meta::start_time_unix; strictly increasing
  // Measured arm state: TCP pose in the base frame, x y z qw qx qy qz; joint positions.
  std::array<double, 7> tcp{0, 0, 0, 1, 0, 0, 0};
  std::vector<double> joints;  // Meta::arm_dof values (rad)
  // Measured hand joint angles, kHandJointNames order (rad).
  std::array<double, kHandDof> hand{};
  // Commanded actions at this step: TCP target pose (same layout as tcp), hand joint targets (rad).
  std::array<double, 7> action_tcp{0, 0, 0, 1, 0, 0, 0};
  std::array<double, kHandDof> action_hand{};
  // Teleop state: clutch engaged (1) or paused (0); other buttons as a bit mask.
  uint8_t clutch = 0;
  uint32_t buttons = 0;
  // Bit i set: camera i has images for this frame (set by the writer).
  uint32_t cam_mask = 0;
  // Per camera (Meta::cameras order): how old its image was when this frame's state was read —
  // state stamp minus the image's capture stamp, milliseconds, on one clock (negative: the image
  // was taken after the read, as a recording matched by time pairs them). NaN: not measured
  // (simulation renders the images from the frame's own state; imports; version-1 episodes).
  std::array<float, kMaxCameras> image_age_ms = nan_ages();
  static constexpr std::array<float, kMaxCameras> nan_ages() {
    std::array<float, kMaxCameras> a{};
    for (auto& v : a) v = std::numeric_limits<float>::quiet_NaN();
    return a;
  }
};

// The images of one camera at one frame. color: CV_8UC3 in BGR order (OpenCV's
// convention; stored as ordinary RGB PNG). depth: CV_16UC1 in depth units (Meta depth_scale).
struct CameraFrame {
  cv::Mat color, depth;
};

struct Phase {
  std::string name;     // e.g. "grasp", "place"
  bool success = false;
  int64_t frame = -1;   // frame at which it was reached, -1 if never/unknown
};

struct Annotations {
  std::string outcome = "unknown";  // "success", "failure", "aborted", "unknown"
  std::vector<Phase> phases;
  std::string notes;
  nlohmann::json extra = nlohmann::json::object();
};

// ---- low-dim ROHand unit conversions (EPISODE.md "Hand units") --------------------------
// The ROHand reports ROH_FINGER_ANGLE in signed hundredths of a degree, and takes
// ROH_FINGER_POS_TARGET as 0 (open) .. 65535 (fully bent). Episodes store radians.
double rohand_angle_to_rad(int16_t centidegrees);
int16_t rad_to_rohand_angle(double rad);
// Position <-> angle needs each joint's angle range [open, bent] in radians.
struct HandJointRange { double open_rad, bent_rad; };
// Default ranges of the ROHand (per joint, kHandJointNames order), see EPISODE.md.
const std::array<HandJointRange, kHandDof>& rohand_default_ranges();
uint16_t rad_to_rohand_position(double rad, const HandJointRange& r);
double rohand_position_to_rad(uint16_t pos, const HandJointRange& r);

// ---- writing --------------------------------------------------------------------------
struct WriterOptions {
  int png_compression = 1;  // 0..9 (zlib level); 1 is ~4x faster than 6 at ~10% larger files
  // "none": survives SIGKILL of the writer (the page cache keeps written data);
  // "close": also fsyncs everything at close(); "frame": fsync each frame (power-loss safe).
  std::string sync = "close";
  bool encode_in_parallel = true;  // encode the cameras' PNGs on the dq thread pool
};

class Writer {
 public:
  // Creates the episode directory (must not exist or be empty) and writes meta.json.
  Writer(const stdfs::path& dir, Meta meta, WriterOptions opt = {});
  ~Writer();  // if not closed: leaves the episode un-annotated (as a crash would)
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Appends one frame; images[i] belongs to meta.cameras[i] (images may be empty for a
  // frame without images). frame.seq and cam_mask are set by the writer. Throws dq::Error
  // on non-finite values, non-increasing t, or an image of the wrong size/type.
  void append(const Frame& frame, const std::vector<CameraFrame>& images = {});
  // Writes annotations.json and syncs (per WriterOptions::sync).
  void close(const Annotations& ann);

  int64_t frames_written() const;
  const stdfs::path& dir() const;
  const Meta& meta() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// ---- reading --------------------------------------------------------------------------
class Episode {
 public:
  // Opens an episode: parses meta.json (refusing a newer schema), maps the low-dim log and
  // checks every record (magic, CRC, seq, finite values, increasing time); images are not
  // touched until asked for. Records that fail checks, or that recovery.json excludes, are
  // skipped; see problems(). Throws dq::Error if meta.json is missing or unreadable.
  static Episode open(const stdfs::path& dir);

  const stdfs::path& dir() const { return dir_; }
  std::string name() const { return dir_.filename().string(); }
  const Meta& meta() const { return meta_; }
  const Annotations& annotations() const { return ann_; }
  bool closed() const { return closed_; }  // annotations.json present

  int64_t num_frames() const { return static_cast<int64_t>(frames_.size()); }
  // i-th valid frame (0-based over valid frames; Frame::seq is its number in the log).
  const Frame& frame(int64_t i) const;
  const std::vector<Frame>& frames() const { return frames_; }
  double duration() const;  // t of last frame - t of first, 0 if < 2 frames

  // Decodes the images of valid frame i for camera index cam (only those files).
  CameraFrame images(int64_t i, int cam) const;
  stdfs::path color_path(int64_t seq, int cam) const;
  stdfs::path depth_path(int64_t seq, int cam) const;

  // Measured hand joint angles of all valid frames, N x 6, and commanded hand actions.
  Eigen::MatrixXd hand_states() const;
  Eigen::MatrixXd hand_actions() const;

  // SHA-256 over meta.json, lowdim.bin and annotations.json: what derived data cites.
  std::string content_hash() const;

  // Records skipped while opening, as "lowdim.bin:<offset>: <reason>".
  const std::vector<std::string>& problems() const { return problems_; }

 private:
  stdfs::path dir_;
  Meta meta_;
  Annotations ann_;
  bool closed_ = false;
  std::vector<Frame> frames_;
  std::vector<std::string> problems_;
};

// ---- derived data ---------------------------------------------------------------------
// Derived arrays live in <episode>/derived/<name>.npy with <name>.json beside, recording
// the episode content_hash() it was computed from, the producer and its provenance. Raw
// files are never touched.
void write_derived(const Episode& ep, const std::string& name, const std::string& npy_bytes,
                   const nlohmann::json& provenance);
// Returns the .npy bytes; throws dq::Error if missing, or stale (episode changed since).
std::string read_derived(const Episode& ep, const std::string& name);
// As read_derived (same staleness and hash checks), but the .npy file stays mapped in memory.
std::shared_ptr<const fs::MappedFile> map_derived(const Episode& ep, const std::string& name);
bool has_derived(const Episode& ep, const std::string& name);

// ---- datasets -------------------------------------------------------------------------
struct EpisodeSummary {
  std::string name;  // directory name
  std::string task, outcome, source;
  int64_t frames = 0;
  double duration = 0;
  int cameras = 0;
};

class Dataset {
 public:
  // Opens a dataset directory: every subdirectory holding a meta.json, in name order.
  // Uses index.json when it is current; otherwise scans (and does not write). Throws dq::Error
  // for a folder that is not a dataset (no episode folder and no index.json) or is an episode.
  static Dataset open(const stdfs::path& dir);
  const stdfs::path& dir() const { return dir_; }
  const std::vector<EpisodeSummary>& episodes() const { return episodes_; }
  Episode episode(size_t i) const { return Episode::open(dir_ / episodes_[i].name); }
  stdfs::path episode_dir(size_t i) const { return dir_ / episodes_[i].name; }
  // SHA-256 over the episodes' names and content hashes (not image bytes): the dataset's
  // identity in provenance records.
  std::string fingerprint() const;
  // Episode names of a split written by `dq data split` (splits/<split>.json, key "train" or
  // "val"); throws dq::Error if absent.
  std::vector<std::string> split(const std::string& split_name, const std::string& part) const;

  // Rewrites <dir>/index.json from the episodes on disk (atomically).
  static void write_index(const stdfs::path& dir);
  // Next free "ep_NNNNNN" name in dir.
  static std::string next_episode_name(const stdfs::path& dir);

 private:
  stdfs::path dir_;
  std::vector<EpisodeSummary> episodes_;
};

// ---- JSON (the meta/annotation encodings, shared with the Python reader's view) ---------
nlohmann::json to_json(const CameraInfo& c);
CameraInfo camera_from_json(const nlohmann::json& j, const std::string& where);
// CameraInfo inside a field table (core/config_table.h).
inline nlohmann::json table_to_json(const CameraInfo& c) { return to_json(c); }
inline void table_from_json(const nlohmann::json& j, CameraInfo& c, const std::string& where) {
  c = camera_from_json(j, where);
}
nlohmann::json to_json(const Meta& m);
Meta meta_from_json(const nlohmann::json& j, const std::string& where);
nlohmann::json to_json(const Annotations& a);
Annotations annotations_from_json(const nlohmann::json& j, const std::string& where);

}  // namespace dq::episode
