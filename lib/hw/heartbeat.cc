// The control thread's heartbeat (heartbeat.h).
#include "hw/heartbeat.h"

#include <algorithm>

namespace dq::hw {

Heartbeat::Heartbeat(Backend& backend, double limit_s) : b_(backend), limit_(limit_s) {
  if (limit_ > 0) th_ = std::thread([this] { watch(); });
}

Heartbeat::~Heartbeat() {
  {
    std::lock_guard<std::mutex> l(mu_);
    quit_ = true;
  }
  cv_.notify_all();
  if (th_.joinable()) th_.join();
}

void Heartbeat::beat() {
  std::lock_guard<std::mutex> l(mu_);
  armed_ = true;
  last_ = Clock::now();
}

void Heartbeat::hold() {
  std::lock_guard<std::mutex> l(mu_);
  armed_ = false;
}

void Heartbeat::watch() {
  // Checked every 1/20 of the limit (at most 50 ms): the arm stops within limit_s * 1.05 + 50 ms.
  const auto every = std::chrono::duration<double>(std::min(0.05, limit_ / 20));
  std::unique_lock<std::mutex> l(mu_);
  while (!quit_) {
    cv_.wait_for(l, every);
    if (quit_ || !armed_ || fired_) continue;
    const double silent = std::chrono::duration<double>(Clock::now() - last_).count();
    if (silent > limit_) {
      stalled_ = silent;
      fired_ = true;
      l.unlock();
      b_.safe_stop();  // any thread may call it (backend.h)
      l.lock();
    }
  }
}

}  // namespace dq::hw
