// The ROHand driver (libmodbus) against the emulated hand on a pseudo-terminal (own RTU code):
// frames byte-exact against the protocol, write-on-change, motion and status, and every fault
// the driver must report in one line — timeouts, CRC errors, a stuck motor, a wrong node.
#include "hw/rohand.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <thread>

#include "core/error.h"
#include "hw/internal/modbus_rtu.h"
#include "hw/rohand_emulator.h"

namespace dq::hw {
namespace {

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.where() + ": " + e.what();
  }
  return "";
}

TEST(ModbusRtu, CrcMatchesTheSpecExamples) {
  // Modbus over Serial Line v1.02 / Modicon PI-MBUS-300: "11 03 00 6B 00 03" -> CRC 76 87, and
  // the common "01 03 00 00 00 0A" -> C5 CD (low byte first on the wire).
  auto a = rtu::read_request(0x11, 0x006B, 3);
  EXPECT_EQ(a, (std::vector<uint8_t>{0x11, 0x03, 0x00, 0x6B, 0x00, 0x03, 0x76, 0x87}));
  auto b = rtu::read_request(0x01, 0x0000, 10);
  EXPECT_EQ(b, (std::vector<uint8_t>{0x01, 0x03, 0x00, 0x00, 0x00, 0x0A, 0xC5, 0xCD}));
  EXPECT_TRUE(rtu::crc_ok(a));
  a[3] ^= 1;
  EXPECT_FALSE(rtu::crc_ok(a));
  EXPECT_EQ(rtu::request_length({0x02, 0x10, 0x04, 0x6F, 0x00, 0x06, 0x0C}), 21u);
  EXPECT_FALSE(rtu::request_length({0x02}).has_value());
}

TEST(RoHand, DrivesTheEmulatedHand) {
  RoHandEmulator emu;
  RoHand hand(emu.port());
  EXPECT_EQ(hand.protocol_version(), 0x0100);
  // The first request on the wire: read ROH_PROTOCOL_VERSION (1000 = 0x03E8) of node 2.
  auto req = emu.requests();
  ASSERT_FALSE(req.empty());
  EXPECT_EQ(req[0], rtu::read_request(2, 1000, 1));
  EXPECT_EQ(req[0][0], 0x02);

  const auto& R = episode::rohand_default_ranges();
  std::array<double, 6> fist;
  for (int j = 0; j < 6; ++j) fist[j] = R[j].bent_rad;
  fist[5] = 0.5 * (R[5].open_rad + R[5].bent_rad);
  EXPECT_TRUE(hand.set_targets(fist));
  req = emu.requests();
  // Function 0x10 at ROH_FINGER_POS_TARGET0 (1135 = 0x046F), 6 registers, 12 bytes, big-endian.
  const uint16_t mid = episode::rad_to_rohand_position(fist[5], R[5]);
  std::vector<uint8_t> want = {0x02, 0x10, 0x04, 0x6F, 0x00, 0x06, 0x0C, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF,
                               0xFF, 0xFF, 0xFF, 0xFF, static_cast<uint8_t>(mid >> 8), static_cast<uint8_t>(mid & 0xFF)};
  rtu::append_crc(want);
  EXPECT_EQ(req.back(), want);
  for (int j = 0; j < 5; ++j) EXPECT_EQ(emu.reg(rohand_reg::kPosTarget + j), 65535);
  EXPECT_EQ(emu.target_writes(), 1);
  // Unchanged targets are not re-sent (the vendor's jitter and heating warning).
  EXPECT_FALSE(hand.set_targets(fist));
  EXPECT_EQ(emu.target_writes(), 1);

  // The fingers close at ROH_FINGER_SPEED (65535 / s): closing, then reached.
  auto s = hand.read();
  EXPECT_EQ(s.status[1], 1) << rohand_status_name(s.status[1]);
  std::this_thread::sleep_for(std::chrono::milliseconds(1300));
  s = hand.read();
  for (int j = 0; j < 6; ++j) {
    EXPECT_EQ(s.status[j], 2) << j;
    EXPECT_EQ(s.position[j], emu.reg(rohand_reg::kPosTarget + j)) << j;
    EXPECT_NEAR(s.angle_rad[j], fist[j], 0.01 * M_PI / 180 + 1e-4) << j;  // 1/100 degree + position steps
  }
}

TEST(RoHand, FaultsAreOneLineErrors) {
  RoHandEmulator emu;
  RoHandOptions opt;
  opt.timeout_s = 0.05;
  RoHand hand(emu.port(), opt);
  // One lost answer is retried; two are an error naming the port and the wait.
  emu.drop_next(1);
  const int64_t f0 = hand.frames_sent();
  EXPECT_NO_THROW(hand.read());
  EXPECT_EQ(hand.frames_sent() - f0, 5);  // 4 reads + the retry
  emu.drop_next(2);
  std::string e = error_of([&] { hand.read(); });
  EXPECT_NE(e.find(emu.port() + ": reading register 1145: no answer from ROHand node 2 within 50 ms (2 tries)"),
            std::string::npos) << e;
  emu.corrupt_next(2);
  e = error_of([&] { hand.read(); });
  EXPECT_NE(e.find("fail their CRC"), std::string::npos) << e;
  // A stuck motor: status 5, and writes answer EC04 whose sub-exception the driver names.
  emu.set_stuck(2, true);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(hand.read().status[2], 5);
  e = error_of([&] { hand.set_targets({0.1, 0.2, 0.3, 0.4, 0.5, 0.6}); });
  EXPECT_NE(e.find("EC04 device failure: sub-exception 4 ERR_STATUS_STUCK"), std::string::npos) << e;
  emu.set_stuck(2, false);
  EXPECT_TRUE(hand.set_targets({0.1, 0.2, 0.3, 0.4, 0.5, 0.6}));
  EXPECT_THROW(hand.set_targets({0.1, 0.2, NAN, 0.4, 0.5, 0.6}), Error);
}

TEST(RoHand, WrongPortOrNodeFailsAtOpen) {
  std::string e = error_of([] { RoHand h("/dev/nonexistent-tty"); });
  EXPECT_NE(e.find("cannot open the serial port"), std::string::npos) << e;
  RoHandEmulator emu;
  RoHandOptions opt;
  opt.node_id = 3;  // the emulator is node 2: silence
  opt.timeout_s = 0.05;
  e = error_of([&] { RoHand h(emu.port(), opt); });
  EXPECT_NE(e.find("no answer from ROHand node 3"), std::string::npos) << e;
}

}  // namespace
}  // namespace dq::hw
