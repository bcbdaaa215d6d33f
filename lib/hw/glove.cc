#include "hw/glove.h"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cerrno>
#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"

namespace dq::hw {

std::vector<uint8_t> encode_glove_frame(const GloveFrame& f) {
  std::vector<uint8_t> data;
  if (f.side >= 0) data.push_back(static_cast<uint8_t>(f.side));
  for (uint16_t v : f.raw) {
    data.push_back(static_cast<uint8_t>(v & 0xFF));
    data.push_back(static_cast<uint8_t>(v >> 8));
  }
  std::vector<uint8_t> out = {0x55, 0xAA, static_cast<uint8_t>(data.size())};
  uint8_t lrc = static_cast<uint8_t>(data.size());
  for (uint8_t b : data) {
    out.push_back(b);
    lrc ^= b;
  }
  out.push_back(lrc);
  return out;
}

bool GloveParser::feed(uint8_t b, GloveFrame* out) {
  switch (state_) {
    case kHeader0:
      if (b == 0x55) state_ = kHeader1;
      return false;
    case kHeader1:
      state_ = b == 0xAA ? kCount : (b == 0x55 ? kHeader1 : kHeader0);
      return false;
    case kCount:
      if (b > kGloveMaxData) {
        ++malformed_;
        state_ = kHeader0;
        return false;
      }
      count_ = b;
      got_ = 0;
      lrc_ = b;
      state_ = b > 0 ? kData : kLrc;
      return false;
    case kData:
      data_[got_++] = b;
      lrc_ ^= b;
      if (got_ == count_) state_ = kLrc;
      return false;
    case kLrc: {
      state_ = kHeader0;
      if (b != lrc_) {
        ++bad_lrc_;
        return false;
      }
      const int off = count_ & 1;
      // Six channels, and a side byte (when sent) that is 0 or 1: the XOR check passes one corrupt
      // frame in 256, and a side of 13 is one (found by tests/fuzz/glove).
      if ((count_ - off) / 2 != kGloveChannels || (off && data_[0] > 1)) {
        ++malformed_;
        return false;
      }
      out->side = off ? data_[0] : -1;
      for (int c = 0; c < kGloveChannels; ++c)
        out->raw[c] = static_cast<uint16_t>(data_[off + 2 * c] | (data_[off + 2 * c + 1] << 8));
      ++frames_;
      return true;
    }
  }
  return false;
}

nlohmann::json GloveCalibration::to_json() const {
  return {{"schema", "dq.glove_calibration"}, {"operator", operator_name}, {"open", open}, {"fist", fist}};
}

GloveCalibration GloveCalibration::from_json(const nlohmann::json& j, const std::string& where, double min_span) {
  GloveCalibration c;
  try {
    if (j.value("schema", "") != "dq.glove_calibration") throw Error(where, "not a glove calibration (schema)");
    c.operator_name = j.value("operator", "");
    auto o = j.at("open").get<std::vector<double>>(), f = j.at("fist").get<std::vector<double>>();
    if (o.size() != kGloveChannels || f.size() != kGloveChannels)
      throw Error(where, fmt::format("open and fist need {} channels each", kGloveChannels));
    std::copy(o.begin(), o.end(), c.open.begin());
    std::copy(f.begin(), f.end(), c.fist.begin());
  } catch (const nlohmann::json::exception& e) {
    throw Error(where, std::string("bad glove calibration: ") + e.what());
  }
  for (int k = 0; k < kGloveChannels; ++k)
    if (!(std::abs(c.fist[k] - c.open[k]) >= min_span))
      throw Error(where, fmt::format("channel {} ({}): open {:.0f} and fist {:.0f} differ by less than {:.0f}: the glove "
                                     "did not see that finger move (recalibrate)",
                                     k, episode::kHandJointNames[k], c.open[k], c.fist[k], min_span));
  return c;
}

GloveCalibration GloveCalibration::from_samples(const std::vector<GloveFrame>& open, const std::vector<GloveFrame>& fist,
                                                const std::string& op, double min_span) {
  if (open.empty() || fist.empty()) throw Error("glove calibration", "no frames recorded (is the glove streaming?)");
  auto median = [](const std::vector<GloveFrame>& fr, int c) {
    std::vector<double> v;
    for (const auto& f : fr) v.push_back(f.raw[c]);
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  GloveCalibration c;
  c.operator_name = op;
  for (int k = 0; k < kGloveChannels; ++k) {
    c.open[k] = median(open, k);
    c.fist[k] = median(fist, k);
  }
  return from_json(c.to_json(), "glove calibration of " + (op.empty() ? std::string("the operator") : op), min_span);
}

void GloveCalibration::save(const std::string& path) const { fs::atomic_write(path, to_json().dump(2) + "\n"); }

GloveCalibration GloveCalibration::load(const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(fs::read_file(path));
  } catch (const nlohmann::json::parse_error& e) {
    throw Error(path, fmt::format("invalid JSON at byte {}", e.byte));
  }
  return from_json(j, path);
}

GloveMapper::GloveMapper(const GloveCalibration& cal, const GloveMapperOptions& opt) : cal_(cal), opt_(opt) {
  if (!(opt.alpha > 0 && opt.alpha <= 1)) throw Error("glove mapper", fmt::format("alpha {} outside (0, 1]", opt.alpha));
  if (!(opt.deadband >= 0 && opt.deadband < 1))
    throw Error("glove mapper", fmt::format("deadband {} outside [0, 1)", opt.deadband));
}

std::array<double, kGloveChannels> GloveMapper::map(const GloveFrame& f) {
  std::array<double, kGloveChannels> out;
  for (int k = 0; k < kGloveChannels; ++k) {
    const double t = std::clamp((f.raw[k] - cal_.open[k]) / (cal_.fist[k] - cal_.open[k]), 0.0, 1.0);
    filtered_[k] = primed_ ? opt_.alpha * t + (1 - opt_.alpha) * filtered_[k] : t;
    if (!primed_ || std::abs(filtered_[k] - held_[k]) > opt_.deadband) held_[k] = filtered_[k];
    const auto& r = opt_.ranges[k];
    out[k] = r.open_rad + held_[k] * (r.bent_rad - r.open_rad);
  }
  primed_ = true;
  return out;
}

Glove::Glove(const std::string& port) : port_(port) {
  fd_ = ::open(port.c_str(), O_RDONLY | O_NOCTTY | O_NONBLOCK);
  if (fd_ < 0) throw Error(port, fmt::format("cannot open the glove's serial port: {}", std::strerror(errno)));
  termios t{};
  if (tcgetattr(fd_, &t) == 0) {
    cfmakeraw(&t);
    cfsetispeed(&t, B115200);
    cfsetospeed(&t, B115200);
    tcsetattr(fd_, TCSANOW, &t);
  }
}

Glove::~Glove() {
  if (fd_ >= 0) ::close(fd_);
}

bool Glove::read(GloveFrame* out, double timeout_s) {
  using clock = std::chrono::steady_clock;
  const auto deadline = clock::now() + std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(timeout_s));
  while (true) {
    while (buf_pos_ < buf_len_)
      if (parser_.feed(buf_[buf_pos_++], out)) return true;
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - clock::now()).count();
    if (left < 0) return false;  // 0: one poll without waiting (timeout_s 0 still reads what arrived)
    pollfd p{fd_, POLLIN, 0};
    const int r = poll(&p, 1, static_cast<int>(left));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) throw Error(port_, fmt::format("glove: poll failed: {}", std::strerror(errno)));
    if (r == 0) return false;
    const ssize_t n = ::read(fd_, buf_.data(), buf_.size());
    if (n > 0) {
      buf_len_ = static_cast<int>(n);
      buf_pos_ = 0;
    } else if (n == 0 || (errno != EAGAIN && errno != EINTR) || (p.revents & (POLLHUP | POLLERR))) {
      throw Error(port_, "the glove's serial port closed (glove unplugged?)");
    }
  }
}

}  // namespace dq::hw
