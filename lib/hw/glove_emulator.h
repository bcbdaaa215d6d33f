// hw: an emulated gForce glove on a pseudo-terminal: streams glove frames (glove.h) at a fixed
// rate from a table of raw channel readings (looped), for tests and for trying dq without the
// glove. Faults on demand: frames with a wrong LRC, and unplugging (the pseudo-terminal closes:
// a reader sees its port vanish).
//
// Threading: streams on its own thread; its methods may be called from any thread.
#pragma once
#include <array>
#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "hw/glove.h"

namespace dq::hw {

struct GloveEmulatorOptions {
  double rate_hz = 100;
  int side = 1;  // sent side byte: 0 left, 1 right, -1 none
};

class GloveEmulator {
 public:
  // rows: raw readings per frame (looped); empty = a slow open/close cycle of every finger
  // between 800 (open) and 3200 (fist) raw units, period 4 s.
  explicit GloveEmulator(std::vector<std::array<uint16_t, kGloveChannels>> rows = {}, const GloveEmulatorOptions& opt = {});
  ~GloveEmulator();
  GloveEmulator(const GloveEmulator&) = delete;
  GloveEmulator& operator=(const GloveEmulator&) = delete;

  const std::string& port() const { return port_; }
  void corrupt_next(int n);  // the next n frames carry a wrong LRC
  void unplug();             // stops streaming and closes the pseudo-terminal
  void go_silent();          // stops streaming, the port left open (a hung glove: no error, no frames)
  int64_t frames_sent() const { return sent_; }

  // Reads a table of raw channel readings: one frame per line, 6 integers 0..65535 separated by
  // commas or blanks; '#' starts a comment. Throws dq::Error naming the file and line.
  static std::vector<std::array<uint16_t, kGloveChannels>> load_rows(const std::string& path);

 private:
  void stream();
  std::vector<std::array<uint16_t, kGloveChannels>> rows_;
  GloveEmulatorOptions opt_;
  int master_ = -1;
  std::string port_;
  std::mutex mu_;
  int corrupt_ = 0;
  std::atomic<int64_t> sent_{0};
  std::atomic<bool> stop_{false}, silent_{false};
  std::thread thread_;
};

}  // namespace dq::hw
