// dq/hw: the control thread's heartbeat. The control loop beats once per tick; a watchdog thread
// stops the arm (Backend::safe_stop) when no beat came for `limit_s` — the control thread is
// blocked somewhere (a synchronous write on a stalled disk, a full recorder queue, a driver call
// that never returns) and nothing is watching the inputs, the cameras or the dead-man while the
// arm tracks its last target. The loop sees fired() when it runs again and ends in one line.
//
// The check is armed by the first beat (start-up, which may wait for the first camera frame, is
// not a tick) and suspended by hold() until the next beat, for a stage with its own limit (sync
// inference on the control thread: the inference watchdog). limit_s <= 0 disables it.
//
// Threading: beat() and hold() from the control thread; fired() and stalled_s() from any thread.
#pragma once
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "hw/backend.h"

namespace dq::hw {

// A tick longer than this stops the arm unless the caller says otherwise (dq deploy --heartbeat).
inline constexpr double kDefaultHeartbeatS = 2.0;

class Heartbeat {
 public:
  Heartbeat(Backend& backend, double limit_s);
  ~Heartbeat();  // joins the watchdog thread
  Heartbeat(const Heartbeat&) = delete;
  Heartbeat& operator=(const Heartbeat&) = delete;

  void beat();  // this tick is alive (arms the check on the first call)
  void hold();  // suspend the check until the next beat()
  bool fired() const { return fired_.load(); }
  double limit_s() const { return limit_; }
  double stalled_s() const { return stalled_.load(); }  // how long the control thread had been silent when it fired

 private:
  void watch();
  using Clock = std::chrono::steady_clock;
  Backend& b_;
  const double limit_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool armed_ = false, quit_ = false;
  Clock::time_point last_;
  std::atomic<bool> fired_{false};
  std::atomic<double> stalled_{0};
  std::thread th_;  // last: started once the members exist
};

}  // namespace dq::hw
