// The playback camera (one camera of a recorded episode, streamed at its frame times) and the
// camera a rig names.
#include "hw/camera.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>

#include <fmt/format.h>

#include "core/error.h"
#include "hw/internal/recent_frames.h"
#if DQ_HAVE_REALSENSE
#include "hw/internal/realsense_camera.h"
#endif

namespace dq::hw {

namespace {

double steady_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

class PlaybackCamera : public Camera {
 public:
  PlaybackCamera(const std::string& dir, const std::string& name, const PlaybackOptions& opt)
      : ep_(episode::Episode::open(dir)), opt_(opt), where_(fmt::format("camera {} (playback of {})", name, dir)) {
    const auto& cams = ep_.meta().cameras;
    for (size_t i = 0; i < cams.size(); ++i)
      if (cams[i].name == name) cam_ = static_cast<int>(i);
    if (cam_ < 0) {
      std::string have;
      for (const auto& c : cams) have += (have.empty() ? "" : ", ") + c.name;
      throw Error(dir, fmt::format("no camera '{}' in this episode (it has: {})", name, have.empty() ? "none" : have));
    }
    if (!(opt.speed > 0)) throw Error(where_, "playback speed must be positive");
    info_ = cams[cam_];
    for (int64_t i = 0; i < ep_.num_frames(); ++i)
      if (ep_.frame(i).cam_mask & (1u << cam_)) with_images_.push_back(i);
    if (with_images_.empty()) throw Error(dir, fmt::format("camera '{}' has no frame with images", name));
    const double span = ep_.frame(with_images_.back()).t - ep_.frame(with_images_.front()).t;
    period_ = (with_images_.size() > 1 ? span / static_cast<double>(with_images_.size() - 1) : 0.1) / opt.speed;
    thread_ = std::thread([this] { stream(); });
  }
  ~PlaybackCamera() override {
    {
      std::lock_guard<std::mutex> l(mu_);  // under the lock: the stream thread cannot miss it
      quit_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }

  std::string driver() const override { return "playback"; }
  const episode::CameraInfo& info() const override { return info_; }

  int64_t grab(episode::CameraFrame& f, double* stamp, double timeout_s) override {
    return recent_.copy_newest(f, stamp, timeout_s, where_);
  }
  int64_t grab_nearest(double target, episode::CameraFrame& f, double* stamp, double timeout_s) override {
    return recent_.copy_nearest(target, f, stamp, timeout_s, where_);
  }
  double frame_period_s() const override { return period_; }

 private:
  // The camera's thread: decodes each frame ahead of its time, publishes it at its time. The
  // schedule starts when the first frame is published (its decoding, slow on a loaded machine,
  // would otherwise shorten the first period and every frame would come early relative to it).
  void stream() {
    double start = -1;
    const double t_first = ep_.frame(with_images_.front()).t;
    const double span = ep_.frame(with_images_.back()).t - t_first;
    const double period = with_images_.size() > 1 ? span / (with_images_.size() - 1) : 0.1;
    double offset = 0;  // recording time of the loop's start, relative to t_first
    try {
      for (size_t k = 0;; ++k) {
        if (k == with_images_.size()) {
          if (!opt_.loop) return;  // the last frame stays the latest
          k = 0;
          offset += span + period;
        }
        episode::CameraFrame next = ep_.images(with_images_[k], cam_);
        if (start < 0) start = steady_s();
        const double due = start + (offset + ep_.frame(with_images_[k]).t - t_first) / opt_.speed;
        {
          std::unique_lock<std::mutex> l(mu_);
          if (cv_.wait_for(l, std::chrono::duration<double>(std::max(0.0, due - steady_s())), [this] { return quit_.load(); }))
            return;
        }
        recent_.publish(steady_s(), [&](episode::CameraFrame& f) { f = std::move(next); });
      }
    } catch (...) {
      recent_.fail(std::current_exception());
    }
  }

  episode::Episode ep_;
  PlaybackOptions opt_;
  std::string where_;
  int cam_ = -1;
  double period_ = 0.1;  // wall-clock seconds between frames
  episode::CameraInfo info_;
  std::vector<int64_t> with_images_;
  std::mutex mu_;  // the schedule's wait, ended early by quit_
  std::condition_variable cv_;
  internal::RecentFrames recent_;
  std::atomic<bool> quit_{false};
  std::thread thread_;  // last: started once the members exist
};

}  // namespace

std::unique_ptr<Camera> make_playback_camera(const std::string& episode_dir, const std::string& camera,
                                             const PlaybackOptions& opt) {
  return std::make_unique<PlaybackCamera>(episode_dir, camera, opt);
}

std::unique_ptr<Camera> make_camera(const CameraSpec& spec, const std::string& rig_path) {
  if (spec.driver == "playback") {
    if (spec.source.empty())
      throw Error(rig_path, fmt::format("camera {}: driver playback needs 'source' (an episode folder)", spec.name));
    PlaybackOptions po;
    po.loop = spec.loop;
    return make_playback_camera(spec.source, spec.name, po);
  }
  if (spec.driver == "realsense") {
#if DQ_HAVE_REALSENSE
    return internal::make_realsense_camera(spec, rig_path);
#else
    throw Error(rig_path, fmt::format("camera {}: driver 'realsense' needs librealsense2, which this build does not "
                                      "include (install Intel's librealsense2-dev and rebuild; driver: playback plays a "
                                      "recorded episode's camera instead)",
                                      spec.name));
#endif
  }
  throw Error(rig_path, fmt::format("camera {}: driver '{}' unknown (playback, realsense)", spec.name, spec.driver));
}

}  // namespace dq::hw
