// hw: the OyMotion gForce data glove over USB CDC-ACM (a serial port, 115200 8N1), from
// OyMotion's public glove demos (roh_demos glove_ctrled_rohand): each frame is
//   0x55 0xAA  count  data[count]  LRC,   LRC = XOR of count and the data bytes,
// where data is an optional side byte (present when count is odd: 0 left, 1 right) followed by
// one little-endian uint16 per channel, 6 channels in ROHand joint order (thumb flexion, index,
// middle, ring, little, thumb rotation).
//
// Raw readings become hand joint angles through a per-operator calibration (the raw value of
// each channel with the hand open and in a fist, `dq rig calibrate-glove`), a linear
// joint-to-joint map onto the ROHand ranges (the paper's joint correspondence), a dead-band and
// an exponential filter (GloveMapper).
//
// Errors: dq::Error naming the port (unplugged, silent past the timeout) or the calibration
// file. Threading: one thread per Glove. Allocation: Glove::read and GloveMapper::map allocate
// nothing.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data_formats/episode.h"

namespace dq::hw {

inline constexpr int kGloveChannels = episode::kHandDof;
inline constexpr int kGloveMaxData = 64;  // the demos' MAX_PROTOCOL_DATA_SIZE

struct GloveFrame {
  int side = -1;  // -1 not sent, 0 left, 1 right
  std::array<uint16_t, kGloveChannels> raw{};
};

// The frame's bytes (for emulators and tests).
std::vector<uint8_t> encode_glove_frame(const GloveFrame& f);

// Byte-stream decoder: feed() whatever arrived; complete, valid frames come out. Corrupt input
// (bad LRC, a count beyond 64, a wrong channel count, a side byte other than 0 or 1) is counted
// and skipped, resynchronising on the next header.
class GloveParser {
 public:
  // Consumes one byte; true when it completed a valid frame (then *out holds it).
  bool feed(uint8_t b, GloveFrame* out);
  int64_t frames() const { return frames_; }
  int64_t bad_lrc() const { return bad_lrc_; }
  int64_t malformed() const { return malformed_; }  // oversized count, not 6 channels, or a bad side byte

 private:
  enum State { kHeader0, kHeader1, kCount, kData, kLrc } state_ = kHeader0;
  uint8_t count_ = 0, got_ = 0, lrc_ = 0;
  std::array<uint8_t, kGloveMaxData> data_{};
  int64_t frames_ = 0, bad_lrc_ = 0, malformed_ = 0;
};

// Per-operator calibration: each channel's raw value with the hand open and in a fist (either
// may be the larger: the map follows the sign).
struct GloveCalibration {
  std::string operator_name;
  std::array<double, kGloveChannels> open{}, fist{};
  nlohmann::json to_json() const;
  // Throws dq::Error naming `where` on missing fields or a channel whose open and fist readings
  // are closer than `min_span` raw units (the glove did not see that finger move).
  static GloveCalibration from_json(const nlohmann::json& j, const std::string& where, double min_span = 50);
  // From frames recorded with the hand open and in a fist (medians per channel).
  static GloveCalibration from_samples(const std::vector<GloveFrame>& open, const std::vector<GloveFrame>& fist,
                                       const std::string& operator_name, double min_span = 50);
  void save(const std::string& path) const;  // atomically
  static GloveCalibration load(const std::string& path);
};

struct GloveMapperOptions {
  double deadband = 0.01;  // normalised closure (0 open .. 1 fist): smaller changes are held
  double alpha = 0.5;      // exponential filter weight of the new sample (1 = no filtering)
  std::array<episode::HandJointRange, kGloveChannels> ranges = episode::rohand_default_ranges();
};

class GloveMapper {
 public:
  GloveMapper(const GloveCalibration& cal, const GloveMapperOptions& opt = {});
  // Raw channels -> joint angles (rad): closure t = clamp((raw - open) / (fist - open), 0, 1),
  // filtered and dead-banded, then open_rad + t (bent_rad - open_rad).
  std::array<double, kGloveChannels> map(const GloveFrame& f);
  void reset() { primed_ = false; }

 private:
  GloveCalibration cal_;
  GloveMapperOptions opt_;
  bool primed_ = false;
  std::array<double, kGloveChannels> filtered_{}, held_{};
};

// The glove on a serial port.
class Glove {
 public:
  explicit Glove(const std::string& port);
  ~Glove();
  Glove(const Glove&) = delete;
  Glove& operator=(const Glove&) = delete;
  // The next valid frame, waiting at most timeout_s; false on timeout. Throws dq::Error when the
  // port is gone (glove unplugged).
  bool read(GloveFrame* out, double timeout_s);
  const GloveParser& parser() const { return parser_; }

 private:
  std::string port_;
  int fd_ = -1;
  GloveParser parser_;
  std::array<uint8_t, 256> buf_{};
  int buf_len_ = 0, buf_pos_ = 0;
};

}  // namespace dq::hw
