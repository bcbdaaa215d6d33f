// The gForce glove: the frame parser on clean and corrupt byte streams (bytes built by hand from
// the protocol), calibration and the joint map, and the device read through the emulated glove
// on a pseudo-terminal, including corrupted frames and unplugging.
#include "hw/glove.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "core/error.h"
#include "core/fs.h"
#include "hw/glove_emulator.h"
#include "tests/testing/testing.h"

namespace dq::hw {
namespace {

std::vector<GloveFrame> parse_all(GloveParser& p, const std::vector<uint8_t>& bytes) {
  std::vector<GloveFrame> out;
  GloveFrame f;
  for (uint8_t b : bytes)
    if (p.feed(b, &f)) out.push_back(f);
  return out;
}

TEST(GloveParser, DecodesTheProtocolsFrames) {
  // Right-hand glove (side byte 1), channels 0x0102, 0x0304, ... little-endian; LRC by hand.
  std::vector<uint8_t> frame = {0x55, 0xAA, 13, 0x01, 0x02, 0x01, 0x04, 0x03, 0x06, 0x05, 0x08, 0x07, 0x0A, 0x09, 0x0C, 0x0B};
  uint8_t lrc = 13;
  for (size_t i = 3; i < frame.size(); ++i) lrc ^= frame[i];
  frame.push_back(lrc);
  GloveFrame want;
  want.side = 1;
  want.raw = {0x0102, 0x0304, 0x0506, 0x0708, 0x090A, 0x0B0C};
  EXPECT_EQ(encode_glove_frame(want), frame);
  GloveParser p;
  auto got = parse_all(p, frame);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].side, 1);
  EXPECT_EQ(got[0].raw, want.raw);
  // Without the side byte (count 12, even).
  want.side = -1;
  got = parse_all(p, encode_glove_frame(want));
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].side, -1);
}

TEST(GloveParser, SkipsCorruptInputAndResynchronises) {
  GloveFrame a;
  a.raw = {100, 200, 300, 400, 500, 600};
  GloveFrame b = a;
  b.raw[3] = 4000;
  std::vector<uint8_t> s = {0x00, 0x55, 0x13, 0xAA};  // garbage, a lone header byte
  auto bad = encode_glove_frame(a);
  bad.back() ^= 1;  // wrong LRC
  s.insert(s.end(), bad.begin(), bad.end());
  s.insert(s.end(), {0x55, 0xAA, 65});  // count beyond 64
  std::vector<uint8_t> four = {0x55, 0xAA, 8, 1, 0, 2, 0, 3, 0, 4, 0};  // 4 channels
  uint8_t l = 8;
  for (size_t i = 3; i < four.size(); ++i) l ^= four[i];
  four.push_back(l);
  s.insert(s.end(), four.begin(), four.end());
  auto ok = encode_glove_frame(b);
  s.insert(s.end(), {0x55, 0x55});
  s.insert(s.end(), ok.begin() + 1, ok.end());  // "55 55 AA ...": the second 55 starts the frame
  GloveParser p;
  auto got = parse_all(p, s);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].raw, b.raw);
  EXPECT_EQ(p.bad_lrc(), 1);
  EXPECT_EQ(p.malformed(), 2);
}

// Found by the glove fuzz harness (tests/fuzz/corpus/glove/crash_side_byte): a frame whose side
// byte was neither 0 (left) nor 1 (right) but whose LRC matched came out as a valid frame.
TEST(GloveParser, ASideByteOtherThanLeftOrRightIsMalformed) {
  GloveFrame a;
  a.side = 1;
  a.raw = {100, 200, 300, 400, 500, 600};
  auto bad = encode_glove_frame(a);
  bad[3] = 13;    // the side byte
  bad.back() ^= 1 ^ 13;  // the LRC still matches
  const auto ok = encode_glove_frame(a);
  std::vector<uint8_t> s(bad);
  s.insert(s.end(), ok.begin(), ok.end());
  GloveParser p;
  const auto got = parse_all(p, s);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].side, 1);
  EXPECT_EQ(p.malformed(), 1);
  EXPECT_EQ(p.bad_lrc(), 0);
}

TEST(GloveCalibration, MapsOpenAndFistOntoTheJointRanges) {
  std::vector<GloveFrame> open(5), fist(5);
  for (int i = 0; i < 5; ++i)
    for (int c = 0; c < 6; ++c) {
      open[i].raw[c] = static_cast<uint16_t>(800 + i);  // median 802
      fist[i].raw[c] = static_cast<uint16_t>(c == 5 ? 100 : 3200 - i);  // thumb rotation reads downwards
    }
  open[2].raw[0] = 60000;  // a glitch in place of 802: the median (of 800 801 803 804 60000) ignores it
  auto cal = GloveCalibration::from_samples(open, fist, "alice");
  EXPECT_DOUBLE_EQ(cal.open[0], 803);
  EXPECT_DOUBLE_EQ(cal.open[1], 802);
  EXPECT_DOUBLE_EQ(cal.fist[1], 3198);
  GloveMapperOptions mo;
  mo.alpha = 1;
  mo.deadband = 0.02;
  GloveMapper m(cal, mo);
  const auto& R = episode::rohand_default_ranges();
  GloveFrame f;
  f.raw = {802, 3198, 2000, 0, 65535, 451};  // open, fist, half, below open, beyond fist, half (inverted)
  auto q = m.map(f);
  EXPECT_NEAR(q[0], R[0].open_rad, 1e-12);
  EXPECT_NEAR(q[1], R[1].bent_rad, 1e-12);
  EXPECT_NEAR(q[2], R[2].open_rad + (2000.0 - 802) / (3198 - 802) * (R[2].bent_rad - R[2].open_rad), 1e-12);
  EXPECT_NEAR(q[3], R[3].open_rad, 1e-12);
  EXPECT_NEAR(q[4], R[4].bent_rad, 1e-12);
  EXPECT_NEAR(q[5], R[5].open_rad + (451.0 - 802) / (100 - 802) * (R[5].bent_rad - R[5].open_rad), 1e-12);
  // The dead-band holds changes below 2% of the closure, then follows.
  f.raw[2] = 2000 + 30;  // 1.25%
  EXPECT_EQ(m.map(f)[2], q[2]);
  f.raw[2] = 2000 + 60;  // 2.5%
  EXPECT_GT(m.map(f)[2], q[2]);
  // Save, load, and refuse a channel that never moved.
  dq::testing::TempDir tmp;
  cal.save((tmp / "alice.json").string());
  auto back = GloveCalibration::load((tmp / "alice.json").string());
  EXPECT_EQ(back.fist, cal.fist);
  EXPECT_EQ(back.operator_name, "alice");
  for (auto& fr : fist) fr.raw[4] = 810;
  try {
    GloveCalibration::from_samples(open, fist, "bob");
    FAIL() << "a finger that never moved was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("channel 4 (little)"), std::string::npos) << e.what();
  }
}

TEST(Glove, ReadsTheEmulatedGloveAndReportsUnplugging) {
  std::vector<std::array<uint16_t, 6>> rows;
  for (int i = 0; i < 50; ++i) rows.push_back({static_cast<uint16_t>(i), 1, 2, 3, 4, 5});
  GloveEmulatorOptions eo;
  eo.rate_hz = 200;
  GloveEmulator emu(rows, eo);
  Glove glove(emu.port());
  GloveFrame f;
  ASSERT_TRUE(glove.read(&f, 1.0));
  EXPECT_EQ(f.side, 1);
  EXPECT_EQ(f.raw[1], 1);
  // Frames come in order (consecutive first channels, modulo frames dropped before we opened).
  int prev = f.raw[0], in_order = 0;
  for (int k = 0; k < 20; ++k) {
    ASSERT_TRUE(glove.read(&f, 1.0));
    in_order += f.raw[0] == (prev + 1) % 50;
    prev = f.raw[0];
  }
  EXPECT_GE(in_order, 19);
  emu.corrupt_next(3);
  for (int k = 0; k < 10; ++k) ASSERT_TRUE(glove.read(&f, 1.0));
  EXPECT_EQ(glove.parser().bad_lrc(), 3);
  emu.unplug();
  try {
    for (int k = 0; k < 100; ++k) glove.read(&f, 0.2);
    FAIL() << "unplugging went unnoticed";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), emu.port());
    EXPECT_NE(std::string(e.what()).find("glove unplugged"), std::string::npos) << e.what();
  }
  EXPECT_THROW(Glove("/dev/nonexistent-glove"), Error);
}

TEST(GloveEmulator, LoadsChannelTables) {
  dq::testing::TempDir tmp;
  fs::atomic_write(tmp / "ok.csv", "# thumb index middle ring little rot\n1,2,3,4,5,6\n7 8 9 10 11 12\n");
  auto rows = GloveEmulator::load_rows((tmp / "ok.csv").string());
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[1][5], 12);
  fs::atomic_write(tmp / "bad.csv", "1,2,3,4,5,6\n1,2,3\n");
  try {
    GloveEmulator::load_rows((tmp / "bad.csv").string());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(e.where().find("bad.csv:2"), std::string::npos) << e.where();
  }
}

}  // namespace
}  // namespace dq::hw
