#include "hw/glove_emulator.h"

#include <fcntl.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"

namespace dq::hw {

GloveEmulator::GloveEmulator(std::vector<std::array<uint16_t, kGloveChannels>> rows, const GloveEmulatorOptions& opt)
    : rows_(std::move(rows)), opt_(opt) {
  if (!(opt.rate_hz > 0 && opt.rate_hz <= 2000)) throw Error("glove emulator", fmt::format("rate {} Hz outside (0, 2000]", opt.rate_hz));
  if (rows_.empty()) {
    const int n = static_cast<int>(std::lround(4 * opt.rate_hz));
    for (int i = 0; i < n; ++i) {
      std::array<uint16_t, kGloveChannels> r;
      for (int c = 0; c < kGloveChannels; ++c)
        r[c] = static_cast<uint16_t>(std::lround(2000 - 1200 * std::cos(2 * M_PI * i / n + 0.3 * c)));
      rows_.push_back(r);
    }
  }
  master_ = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (master_ < 0 || grantpt(master_) != 0 || unlockpt(master_) != 0)
    throw Error("/dev/ptmx", fmt::format("cannot create a pseudo-terminal: {}", std::strerror(errno)));
  char name[128];
  if (ptsname_r(master_, name, sizeof name) != 0) throw Error("/dev/ptmx", "ptsname failed");
  port_ = name;
  int s = ::open(name, O_RDWR | O_NOCTTY);  // raw mode before any byte is queued
  if (s >= 0) {
    termios t{};
    tcgetattr(s, &t);
    cfmakeraw(&t);
    tcsetattr(s, TCSANOW, &t);
    ::close(s);
  }
  thread_ = std::thread([this] { stream(); });
}

GloveEmulator::~GloveEmulator() { unplug(); }

void GloveEmulator::corrupt_next(int n) {
  std::lock_guard<std::mutex> l(mu_);
  corrupt_ = n;
}

void GloveEmulator::go_silent() { silent_ = true; }

void GloveEmulator::unplug() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> l(mu_);
  if (master_ >= 0) ::close(master_);
  master_ = -1;
}

void GloveEmulator::stream() {
  using clock = std::chrono::steady_clock;
  const auto period = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(1.0 / opt_.rate_hz));
  auto next = clock::now();
  size_t i = 0;
  while (!stop_) {
    GloveFrame f;
    f.side = opt_.side;
    f.raw = rows_[i++ % rows_.size()];
    auto bytes = encode_glove_frame(f);
    {
      std::lock_guard<std::mutex> l(mu_);
      if (corrupt_ > 0) {
        --corrupt_;
        bytes.back() ^= 0x5A;
      }
      // Non-blocking: with no reader the pseudo-terminal fills and frames are dropped, as a
      // USB CDC device's are.
      if (master_ >= 0 && !silent_ && ::write(master_, bytes.data(), bytes.size()) == static_cast<ssize_t>(bytes.size())) ++sent_;
    }
    next += period;
    std::this_thread::sleep_until(next);
  }
}

std::vector<std::array<uint16_t, kGloveChannels>> GloveEmulator::load_rows(const std::string& path) {
  std::istringstream in(fs::read_file(path));
  std::vector<std::array<uint16_t, kGloveChannels>> rows;
  std::string line;
  for (int ln = 1; std::getline(in, line); ++ln) {
    line = line.substr(0, line.find('#'));
    for (char& ch : line)
      if (ch == ',' || ch == '\t' || ch == ';') ch = ' ';
    std::istringstream ls(line);
    std::vector<long> v;
    long x;
    while (ls >> x) v.push_back(x);
    if (!ls.eof()) throw Error(fmt::format("{}:{}", path, ln), "not a number");
    if (v.empty()) continue;
    if (v.size() != kGloveChannels) throw Error(fmt::format("{}:{}", path, ln), fmt::format("{} values, need {}", v.size(), kGloveChannels));
    std::array<uint16_t, kGloveChannels> r;
    for (int c = 0; c < kGloveChannels; ++c) {
      if (v[c] < 0 || v[c] > 65535) throw Error(fmt::format("{}:{}", path, ln), fmt::format("value {} outside 0..65535", v[c]));
      r[c] = static_cast<uint16_t>(v[c]);
    }
    rows.push_back(r);
  }
  if (rows.empty()) throw Error(path, "no rows of channel readings");
  return rows;
}

}  // namespace dq::hw
