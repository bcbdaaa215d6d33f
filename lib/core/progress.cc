#include "core/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fmt/format.h>

#include "core/log.h"

namespace dq {

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) return fmt::format("{:.1f}s", s);
  auto t = static_cast<int64_t>(s + 0.5);
  if (t < 3600) return fmt::format("{}:{:02}", t / 60, t % 60);
  return fmt::format("{}:{:02}:{:02}", t / 3600, (t / 60) % 60, t % 60);
}

double Progress::log_interval() {
  if (const char* e = std::getenv("DQ_PROGRESS_INTERVAL")) {
    char* end = nullptr;
    double v = std::strtod(e, &end);
    if (end != e && v >= 0) return v;
  }
  return 10.0;
}

Progress::Progress(std::string label, int64_t total, std::string unit)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total) {
  tty_ = isatty(STDERR_FILENO) != 0;
  enabled_ = log::level() >= log::Level::kNormal;
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

Progress::~Progress() {
  // Unwinding from an error: the error message is what matters; no summary line.
  if (std::uncaught_exceptions() > 0) {
    std::lock_guard<std::mutex> lock(mu_);
    if (!finished_ && enabled_ && tty_) std::fprintf(stderr, "\r\033[K");
    finished_ = true;
    return;
  }
  finish();
}

double Progress::elapsed_seconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void Progress::advance(int64_t n) {
  std::lock_guard<std::mutex> lock(mu_);
  done_ += n;
  maybe_draw(false);
}

void Progress::set(int64_t d) {
  std::lock_guard<std::mutex> lock(mu_);
  done_ = d;
  maybe_draw(false);
}

void Progress::set_status(std::string s) {
  std::lock_guard<std::mutex> lock(mu_);
  status_ = std::move(s);
}

std::string Progress::line() const {
  double el = elapsed_seconds();
  double rate = el > 0 ? done_ / el : 0.0;
  std::string out = label_;
  if (total_ > 0) {
    double frac = std::min(1.0, static_cast<double>(done_) / total_);
    if (tty_) {
      const int width = 24;
      int fill = static_cast<int>(frac * width);
      out += " [" + std::string(fill, '#') + std::string(width - fill, '.') + "]";
    }
    out += fmt::format(" {:3.0f}% {}/{} {}", frac * 100, done_, total_, unit_);
  } else {
    out += fmt::format(" {} {}", done_, unit_);
  }
  out += rate >= 10 ? fmt::format(", {:.0f} {}/s", rate, unit_) : fmt::format(", {:.2f} {}/s", rate, unit_);
  if (total_ > 0 && rate > 0 && done_ < total_) out += ", ETA " + format_duration((total_ - done_) / rate);
  if (!status_.empty()) out += ", " + status_;
  return out;
}

void Progress::maybe_draw(bool force) {
  if (!enabled_ || finished_) return;
  auto now = std::chrono::steady_clock::now();
  double since = std::chrono::duration<double>(now - last_draw_).count();
  double interval = tty_ ? 0.1 : log_interval();
  if (!force && since < interval) return;
  last_draw_ = now;
  if (tty_) {
    std::fprintf(stderr, "\r\033[K%s: %s", log::prefix().c_str(), line().c_str());
    std::fflush(stderr);
  } else {
    log::write_info(line());
  }
}

void Progress::finish() {
  std::lock_guard<std::mutex> lock(mu_);
  if (finished_) return;
  if (enabled_) {
    double el = elapsed_seconds();
    std::string msg = fmt::format("{}: {} {} in {}", label_, done_, unit_, format_duration(el));
    if (el > 0) msg += fmt::format(" ({:.1f} {}/s)", done_ / el, unit_);
    if (!status_.empty()) msg += ", " + status_;
    if (tty_) std::fprintf(stderr, "\r\033[K");
    log::write_info(msg);
  }
  finished_ = true;
}

}  // namespace dq
