// hw: the OyMotion ROHand over Modbus-RTU (libmodbus), from OyMotion's public "OHand ModBus-RTU
// Protocol V1.0": 115200 8N1, node id 2 by default, holding registers read with function 0x03
// and written with 0x10. Joint order everywhere: thumb flexion, index, middle, ring, little,
// thumb rotation (episode::kHandJointNames). Units: the episode format's (EPISODE.md "Hand
// units") — angles in radians from ROH_FINGER_ANGLE (1/100°), targets as ROH_FINGER_POS_TARGET
// 0 (open) … 65535 (bent) through the joint ranges.
//
// Errors: every failure throws dq::Error whose `where` is the port, with one line saying what
// (no answer within the timeout after the retries, a CRC error, a Modbus exception by name, and
// for EC04 the hand's sub-exception register by name, e.g. a stuck motor).
//
// Threading: one thread per RoHand. Allocation: read() and set_targets() allocate nothing.
#pragma once
#include <array>
#include <cstdint>
#include <string>

#include "data_formats/episode.h"

struct _modbus;

namespace dq::hw {

// Register addresses (holding registers), per joint j at base + j.
namespace rohand_reg {
inline constexpr int kProtocolVersion = 1000;
inline constexpr int kFirmwareVersion = 1001;
inline constexpr int kSubException = 1006;
inline constexpr int kStatus = 1085;     // STATUS0..5 (rohand_status_name)
inline constexpr int kCurrent = 1105;    // CURRENT0..5, mA
inline constexpr int kSpeed = 1125;      // SPEED0..5, logical position / s
inline constexpr int kPosTarget = 1135;  // POS_TARGET0..5, 0 open .. 65535 bent
inline constexpr int kPos = 1145;        // POS0..5
inline constexpr int kAngle = 1165;      // ANGLE0..5, int16, 1/100 degree
}  // namespace rohand_reg

// ROH_FINGER_STATUS codes: 0 opening, 1 closing, 2 position reached, 3 over current,
// 4 force reached, 5 stuck.
const char* rohand_status_name(int status);
// ROH_SUB_EXCEPTION codes (after exception EC04): 1 initialising, 2 waiting for calibration,
// 3 invalid data, 4 motor stuck, 5 operation failed, 6 save failed.
const char* rohand_sub_exception_name(int code);

struct RoHandState {
  std::array<double, episode::kHandDof> angle_rad{};     // ROH_FINGER_ANGLE, radians
  std::array<uint16_t, episode::kHandDof> position{};    // ROH_FINGER_POS
  std::array<uint16_t, episode::kHandDof> status{};      // ROH_FINGER_STATUS
  std::array<uint16_t, episode::kHandDof> current_ma{};  // ROH_FINGER_CURRENT
};

struct RoHandOptions {
  int node_id = 2;
  int baud = 115200;
  double timeout_s = 0.1;  // per answer
  int retries = 1;         // after a timeout or CRC error
  std::array<episode::HandJointRange, episode::kHandDof> ranges = episode::rohand_default_ranges();
};

class RoHand {
 public:
  // Opens the serial port (e.g. /dev/ttyUSB0, or an emulator's pseudo-terminal) and reads the
  // protocol version: a hand that does not answer fails here, not at the first command.
  RoHand(const std::string& port, const RoHandOptions& opt = {});
  ~RoHand();
  RoHand(const RoHand&) = delete;
  RoHand& operator=(const RoHand&) = delete;

  uint16_t protocol_version() const { return protocol_version_; }
  RoHandState read();
  // Sends the joint targets (radians, mapped to positions through the ranges). The vendor warns
  // that re-sending unchanged targets makes the motors jitter and heat: nothing is sent when the
  // positions equal the last ones written. Returns whether a frame was sent.
  bool set_targets(const std::array<double, episode::kHandDof>& rad);
  int64_t frames_sent() const { return frames_; }

 private:
  void read_registers(int addr, int n, uint16_t* out);
  void write_registers(int addr, int n, const uint16_t* v);
  [[noreturn]] void fail(const char* what, int addr, int err);
  std::string port_;
  RoHandOptions opt_;
  _modbus* ctx_ = nullptr;
  uint16_t protocol_version_ = 0;
  bool have_last_ = false;
  std::array<uint16_t, episode::kHandDof> last_{};
  int64_t frames_ = 0;
};

}  // namespace dq::hw
