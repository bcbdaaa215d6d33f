// dq/core: progress for long work. On a TTY, a redrawn bar with count, rate and ETA;
// otherwise (logs, CI) one line every few seconds. Silent with --quiet. Thread-safe.
#pragma once
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace dq {

class Progress {
 public:
  // total = 0 means unknown (no ETA, no bar). unit names what is counted ("frames").
  Progress(std::string label, int64_t total, std::string unit = "it");
  ~Progress();  // calls finish()
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void advance(int64_t n = 1);
  void set(int64_t done);
  // Short free text shown after the rate, e.g. "loss 0.0123".
  void set_status(std::string status);
  // Final line (elapsed, mean rate); idempotent.
  void finish();

  int64_t done() const { return done_; }
  double elapsed_seconds() const;

  // Seconds between log lines when stderr is not a TTY (default 10, env DQ_PROGRESS_INTERVAL).
  static double log_interval();

 private:
  void maybe_draw(bool force);
  std::string line() const;

  std::string label_, unit_, status_;
  int64_t total_, done_ = 0;
  bool tty_, enabled_, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
  mutable std::mutex mu_;
};

// "1:02:03" / "2:03" / "3.2s"
std::string format_duration(double seconds);

}  // namespace dq
