// Internal: a camera's last few frames with their capture stamps, handed from the camera's own
// thread to grab() / grab_nearest() (camera.h) — the playback and RealSense cameras share it.
#pragma once
#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"
#include "data_formats/episode.h"

namespace dq::hw::internal {

class RecentFrames {
 public:
  // Holds the last `keep` frames (at least 1); their buffers are reused, oldest first.
  explicit RecentFrames(int keep = kKeep) : slots_(static_cast<size_t>(std::max(1, keep))) {}
  // The frames a camera holds by default: 8 (267 ms at 30 Hz, 133 ms at 60 Hz — more than one
  // control period at 10 Hz, the period a recorded state waits for its images; teleop_session.h).
  static constexpr int kKeep = 8;

  // The camera's thread: `fill(frame)` writes the new images into the oldest held frame (under
  // the lock), which becomes the newest, numbered one more than the last (0 first) and stamped
  // `stamp`.
  template <class Fill>
  void publish(double stamp, Fill&& fill) {
    {
      std::lock_guard<std::mutex> l(mu_);
      Slot& s = slots_[static_cast<size_t>((newest_ + 1) % static_cast<int64_t>(slots_.size()))];
      fill(s.frame);
      s.stamp = stamp;
      s.number = ++newest_;
    }
    cv_.notify_all();
  }
  // The camera's thread: the stream failed; every later copy rethrows `e`.
  void fail(std::exception_ptr e) {
    {
      std::lock_guard<std::mutex> l(mu_);
      error_ = e;
    }
    cv_.notify_all();
  }
  // Camera::grab(): copies the newest frame (waiting up to timeout_s for the first) and returns its
  // number; throws dq::Error(where, ...) when none came in time, or the stream's failure.
  int64_t copy_newest(episode::CameraFrame& f, double* stamp, double timeout_s, const std::string& where) {
    std::unique_lock<std::mutex> l(mu_);
    wait_first(l, timeout_s, where);
    copy(slot(newest_), f, stamp);
    return newest_;
  }
  // Camera::grab_nearest(): copies the held frame whose stamp is nearest `target` (the earlier on a
  // tie) and returns the newest frame's number, as copy_newest().
  int64_t copy_nearest(double target, episode::CameraFrame& f, double* stamp, double timeout_s,
                       const std::string& where) {
    std::unique_lock<std::mutex> l(mu_);
    wait_first(l, timeout_s, where);
    const Slot* best = nullptr;
    double best_gap = 0;
    for (const Slot& s : slots_) {
      const double gap = std::abs(s.stamp - target);
      if (s.number < 0 || (best && (gap > best_gap || (gap == best_gap && s.stamp > best->stamp)))) continue;
      best = &s, best_gap = gap;
    }
    copy(*best, f, stamp);
    return newest_;
  }

 private:
  struct Slot {
    episode::CameraFrame frame;
    double stamp = 0;
    int64_t number = -1;  // -1: never filled
  };
  const Slot& slot(int64_t number) const { return slots_[static_cast<size_t>(number % static_cast<int64_t>(slots_.size()))]; }
  void wait_first(std::unique_lock<std::mutex>& l, double timeout_s, const std::string& where) {
    if (!cv_.wait_for(l, std::chrono::duration<double>(timeout_s), [this] { return newest_ >= 0 || error_; }))
      throw Error(where, fmt::format("no frame within {:.1f} s", timeout_s));
    if (error_) std::rethrow_exception(error_);
  }
  static void copy(const Slot& s, episode::CameraFrame& f, double* stamp) {
    s.frame.color.copyTo(f.color);
    s.frame.depth.copyTo(f.depth);
    if (stamp) *stamp = s.stamp;
  }

  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Slot> slots_;
  int64_t newest_ = -1;
  std::exception_ptr error_;
};

}  // namespace dq::hw::internal
