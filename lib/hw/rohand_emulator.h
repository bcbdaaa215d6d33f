// hw: an emulated ROHand on a pseudo-terminal, for tests and for trying dq without the hand.
// It serves the ROHand's Modbus-RTU register map (rohand.h) with its own framing code
// (hw/internal/modbus_rtu.h; the driver uses libmodbus), moves each finger toward its target at
// ROH_FINGER_SPEED logical positions per second, reports STATUS (opening / closing / reached /
// stuck) and ANGLE (through the joint ranges), and injects faults on demand: unanswered
// requests (the master times out), answers with a corrupted CRC, a stuck finger (it stops, and
// writes answer EC04 with ROH_SUB_EXCEPTION = 4, as the hand does). Requests with a bad CRC or for
// another node are ignored, as a Modbus slave must. Writes to read-only registers answer EC02.
//
// Threading: the emulator serves on its own thread; its methods may be called from any thread.
#pragma once
#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "data_formats/episode.h"

namespace dq::hw {

struct RoHandEmulatorOptions {
  int node_id = 2;
  std::array<episode::HandJointRange, episode::kHandDof> ranges = episode::rohand_default_ranges();
};

class RoHandEmulator {
 public:
  explicit RoHandEmulator(const RoHandEmulatorOptions& opt = {});
  ~RoHandEmulator();  // stops serving, closes the pseudo-terminal
  RoHandEmulator(const RoHandEmulator&) = delete;
  RoHandEmulator& operator=(const RoHandEmulator&) = delete;

  // The pseudo-terminal's device path (/dev/pts/N): open it as the hand's serial port.
  const std::string& port() const { return port_; }

  // Faults.
  void drop_next(int n);     // leave the next n requests unanswered
  void corrupt_next(int n);  // answer the next n requests with a wrong CRC
  void set_stuck(int joint, bool stuck);

  uint16_t reg(int addr) const;
  // Every well-formed request received (raw bytes, CRC included), and the count of writes
  // (function 0x06 or 0x10) that touched ROH_FINGER_POS_TARGET.
  std::vector<std::vector<uint8_t>> requests() const;
  int64_t target_writes() const;
  int64_t bad_crc_requests() const;

 private:
  void serve();
  void step_motion(double dt);
  std::vector<uint8_t> handle(const std::vector<uint8_t>& req);
  RoHandEmulatorOptions opt_;
  int master_ = -1;
  std::string port_;
  mutable std::mutex mu_;
  std::map<int, uint16_t> regs_;
  std::array<double, episode::kHandDof> pos_{};
  std::array<bool, episode::kHandDof> stuck_{};
  std::vector<std::vector<uint8_t>> requests_;
  int drop_ = 0, corrupt_ = 0;
  int64_t target_writes_ = 0, bad_crc_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace dq::hw
