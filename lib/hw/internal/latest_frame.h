// Internal: a camera's newest frame, handed from the camera's own thread to grab() (camera.h) —
// the playback and RealSense cameras share it.
#pragma once
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <string>

#include <fmt/format.h>

#include "core/error.h"
#include "data_formats/episode.h"

namespace dq::hw::internal {

class LatestFrame {
 public:
  // The camera's thread: `fill(frame)` writes the new images into the held frame (under the lock),
  // which becomes the newest, numbered one more than the last (0 first) and stamped `stamp`.
  template <class Fill>
  void publish(double stamp, Fill&& fill) {
    {
      std::lock_guard<std::mutex> l(mu_);
      fill(frame_);
      stamp_ = stamp;
      ++number_;
    }
    cv_.notify_all();
  }
  // The camera's thread: the stream failed; every later copy_to() rethrows `e`.
  void fail(std::exception_ptr e) {
    {
      std::lock_guard<std::mutex> l(mu_);
      error_ = e;
    }
    cv_.notify_all();
  }
  // Camera::grab(): copies the newest frame (waiting up to timeout_s for the first) and returns its
  // number; throws dq::Error(where, ...) when none came in time, or the stream's failure.
  int64_t copy_to(episode::CameraFrame& f, double* stamp, double timeout_s, const std::string& where) {
    std::unique_lock<std::mutex> l(mu_);
    if (!cv_.wait_for(l, std::chrono::duration<double>(timeout_s), [this] { return number_ >= 0 || error_; }))
      throw Error(where, fmt::format("no frame within {:.1f} s", timeout_s));
    if (error_) std::rethrow_exception(error_);
    frame_.color.copyTo(f.color);
    frame_.depth.copyTo(f.depth);
    if (stamp) *stamp = stamp_;
    return number_;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  episode::CameraFrame frame_;
  double stamp_ = 0;
  int64_t number_ = -1;
  std::exception_ptr error_;
};

}  // namespace dq::hw::internal
