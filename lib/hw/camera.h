// dq/hw: an RGB-D camera as the real backend reads it — its intrinsics (CameraInfo) and its
// frames with their capture times, streamed by the camera's own thread as a RealSense driver
// streams: the newest (what a policy acts on), or the one nearest a given time among the last
// few the camera holds (RecentFrames::kKeep, 8: what a recording pairs with a robot state).
//
// Drivers in this build: `playback` — plays one camera of a recorded episode (rig.yaml
// `cameras: [{name: global_left, driver: playback, source: data/ep_000003}]`, the camera of that
// name in the episode) at the episode's own frame times, looping at the end; for trying the rig
// and deploying a policy against recorded views without cameras, and for tests. `realsense` — an
// Intel RealSense through librealsense2 (colour BGR8 + depth Z16 at the rig's width/height/fps,
// depth aligned to colour, the colour intrinsics, the depth sensor's scale, hardware timestamps in
// the global time domain mapped to the steady clock; with `source: x.bag`, a RealSense recording
// played through the same path instead of a device); librealsense2 is not a Debian package, so it
// is built only when CMake finds it, and otherwise `driver: realsense` is refused in one line
// (make_camera).
//
// Timestamps are on the steady clock (seconds, as xr_clock_s()): the time a frame became the
// camera's latest, as a driver's hardware timestamp mapped to the host clock would be.
// Threading: grab() / grab_nearest() from one thread; the camera streams on its own. Allocation:
// either, into the same frame, allocates nothing once the frame has the camera's size (the
// decoding is on the camera's thread).
#pragma once
#include <memory>
#include <string>

#include "data_formats/episode.h"
#include "hw/rig.h"

namespace dq::hw {

class Camera {
 public:
  virtual ~Camera() = default;
  virtual std::string driver() const = 0;
  // Intrinsics, size, depth scale, serial; base_T_cam as the device knows it (identity for a
  // real camera: the rig's calibration gives the extrinsics).
  virtual const episode::CameraInfo& info() const = 0;
  // Copies the latest frame (waiting up to timeout_s for the first) and returns its number
  // (increasing; the same number twice means no new frame arrived). Throws dq::Error naming the
  // camera when no frame came within the timeout or the stream failed.
  virtual int64_t grab(episode::CameraFrame& f, double* stamp, double timeout_s = 1.0) = 0;
  // Copies the held frame whose capture stamp is nearest `target` (same clock, seconds; the camera
  // holds its last 8 frames), its stamp into *stamp, and returns the newest frame's number, as
  // grab() does (waiting, throwing).
  virtual int64_t grab_nearest(double target, episode::CameraFrame& f, double* stamp, double timeout_s = 1.0) = 0;
  // The time between the camera's frames (seconds), as it streams them; 0 when the driver does not
  // know it (the rig's fps then gives it). The image-age limit's default is three of them (rig.h).
  virtual double frame_period_s() const { return 0; }
};

struct PlaybackOptions {
  bool loop = true;    // start again after the last frame (false: keep the last frame)
  double speed = 1.0;  // playback rate relative to the recording
};

// Plays camera `camera` (by name) of the episode at `episode_dir`. Throws dq::Error naming the
// episode when it cannot be opened, lacks the camera, or has no frame with images of it.
std::unique_ptr<Camera> make_playback_camera(const std::string& episode_dir, const std::string& camera,
                                             const PlaybackOptions& opt = {});

// The camera a rig names (rig.yaml `cameras:`); throws dq::Error(rig_path, ...) for a driver this
// build lacks (realsense).
std::unique_ptr<Camera> make_camera(const CameraSpec& spec, const std::string& rig_path);

}  // namespace dq::hw
