#include "hw/rohand_emulator.h"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <fmt/format.h>

#include "core/error.h"
#include "hw/internal/modbus_rtu.h"
#include "hw/rohand.h"

namespace dq::hw {

namespace {
constexpr int kJ = episode::kHandDof;
constexpr int kFirst = 1000, kLast = 1174;  // the register map
bool writable(int a) {
  return (a >= 1125 && a < 1145) || (a >= 1095 && a < 1105) || (a >= 1115 && a < 1120) || (a >= 1155 && a < 1165) ||
         (a >= 1008 && a <= 1019);
}
}  // namespace

RoHandEmulator::RoHandEmulator(const RoHandEmulatorOptions& opt) : opt_(opt) {
  master_ = posix_openpt(O_RDWR | O_NOCTTY);
  if (master_ < 0 || grantpt(master_) != 0 || unlockpt(master_) != 0)
    throw Error("/dev/ptmx", fmt::format("cannot create a pseudo-terminal: {}", std::strerror(errno)));
  char name[128];
  if (ptsname_r(master_, name, sizeof name) != 0) throw Error("/dev/ptmx", "ptsname failed");
  port_ = name;
  // Raw mode on the slave side until the driver sets its own.
  int s = open(name, O_RDWR | O_NOCTTY);
  if (s >= 0) {
    termios t{};
    tcgetattr(s, &t);
    cfmakeraw(&t);
    tcsetattr(s, TCSANOW, &t);
    close(s);
  }
  for (int a = kFirst; a <= kLast; ++a) regs_[a] = 0;
  regs_[rohand_reg::kProtocolVersion] = 0x0100;
  regs_[rohand_reg::kFirmwareVersion] = 0x0300;
  regs_[1005] = static_cast<uint16_t>(opt.node_id);
  for (int j = 0; j < kJ; ++j) {
    regs_[rohand_reg::kSpeed + j] = 65535;
    regs_[rohand_reg::kStatus + j] = 2;
  }
  step_motion(0);
  thread_ = std::thread([this] { serve(); });
}

RoHandEmulator::~RoHandEmulator() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  if (master_ >= 0) close(master_);
}

void RoHandEmulator::drop_next(int n) {
  std::lock_guard<std::mutex> l(mu_);
  drop_ = n;
}
void RoHandEmulator::corrupt_next(int n) {
  std::lock_guard<std::mutex> l(mu_);
  corrupt_ = n;
}
void RoHandEmulator::set_stuck(int j, bool s) {
  std::lock_guard<std::mutex> l(mu_);
  stuck_.at(j) = s;
}
uint16_t RoHandEmulator::reg(int a) const {
  std::lock_guard<std::mutex> l(mu_);
  auto it = regs_.find(a);
  return it == regs_.end() ? 0 : it->second;
}
std::vector<std::vector<uint8_t>> RoHandEmulator::requests() const {
  std::lock_guard<std::mutex> l(mu_);
  return requests_;
}
int64_t RoHandEmulator::target_writes() const {
  std::lock_guard<std::mutex> l(mu_);
  return target_writes_;
}
int64_t RoHandEmulator::bad_crc_requests() const {
  std::lock_guard<std::mutex> l(mu_);
  return bad_crc_;
}

// Fingers move toward their targets at their speeds (logical positions per second).
void RoHandEmulator::step_motion(double dt) {
  for (int j = 0; j < kJ; ++j) {
    const double target = regs_[rohand_reg::kPosTarget + j];
    const double d = target - pos_[j];
    uint16_t status;
    if (stuck_[j]) {
      status = 5;
    } else if (std::abs(d) < 0.5) {
      pos_[j] = target;
      status = 2;
    } else {
      const double step = regs_[rohand_reg::kSpeed + j] * dt;
      pos_[j] += std::clamp(d, -step, step);
      status = d > 0 ? 1 : 0;
    }
    const auto p = static_cast<uint16_t>(std::lround(pos_[j]));
    regs_[rohand_reg::kPos + j] = p;
    regs_[rohand_reg::kStatus + j] = status;
    regs_[rohand_reg::kAngle + j] =
        static_cast<uint16_t>(episode::rad_to_rohand_angle(episode::rohand_position_to_rad(p, opt_.ranges[j])));
    regs_[rohand_reg::kCurrent + j] = status == 0 || status == 1 ? 300 : (status == 5 ? 1200 : 20);
  }
}

std::vector<uint8_t> RoHandEmulator::handle(const std::vector<uint8_t>& q) {
  const uint8_t node = q[0], fn = q[1];
  auto u16 = [&](size_t i) { return static_cast<uint16_t>((q[i] << 8) | q[i + 1]); };
  auto in_map = [](int a, int n) { return a >= kFirst && a + n - 1 <= kLast; };
  switch (fn) {
    case rtu::kReadHolding: {
      const int a = u16(2), n = u16(4);
      if (n < 1 || n > 125) return rtu::exception_response(node, fn, rtu::kIllegalDataValue);
      if (!in_map(a, n)) return rtu::exception_response(node, fn, rtu::kIllegalDataAddress);
      std::vector<uint16_t> v;
      for (int i = 0; i < n; ++i) v.push_back(regs_[a + i]);
      return rtu::read_response(node, v);
    }
    case rtu::kWriteSingle:
    case rtu::kWriteMultiple: {
      const int a = u16(2);
      const int n = fn == rtu::kWriteSingle ? 1 : u16(4);
      if (fn == rtu::kWriteMultiple && (n < 1 || n > 123 || q[6] != 2 * n))
        return rtu::exception_response(node, fn, rtu::kIllegalDataValue);
      if (!in_map(a, n)) return rtu::exception_response(node, fn, rtu::kIllegalDataAddress);
      for (int i = 0; i < n; ++i)
        if (!writable(a + i)) return rtu::exception_response(node, fn, rtu::kIllegalDataAddress);
      const bool touches_targets = a < rohand_reg::kPosTarget + kJ && a + n > rohand_reg::kPosTarget;
      if (touches_targets)
        for (int j = 0; j < kJ; ++j)
          if (stuck_[j]) {
            regs_[rohand_reg::kSubException] = 4;  // ERR_STATUS_STUCK
            return rtu::exception_response(node, fn, rtu::kDeviceFailure);
          }
      for (int i = 0; i < n; ++i) regs_[a + i] = fn == rtu::kWriteSingle ? u16(4) : u16(7 + 2 * i);
      if (touches_targets) ++target_writes_;
      return fn == rtu::kWriteSingle ? rtu::write_single_response(node, a, u16(4))
                                     : rtu::write_multiple_response(node, a, static_cast<uint16_t>(n));
    }
  }
  return rtu::exception_response(node, fn, rtu::kIllegalFunction);
}

void RoHandEmulator::serve() {
  using clock = std::chrono::steady_clock;
  std::vector<uint8_t> buf;
  auto last_byte = clock::now(), last_motion = clock::now();
  while (!stop_) {
    pollfd p{master_, POLLIN, 0};
    const int r = poll(&p, 1, 2);
    const auto now = clock::now();
    {
      std::lock_guard<std::mutex> l(mu_);
      step_motion(std::chrono::duration<double>(now - last_motion).count());
    }
    last_motion = now;
    if (r > 0 && (p.revents & POLLIN)) {
      uint8_t tmp[512];
      const ssize_t n = ::read(master_, tmp, sizeof tmp);
      if (n > 0) {
        buf.insert(buf.end(), tmp, tmp + n);
        last_byte = now;
      }
    } else if (r > 0 && (p.revents & (POLLHUP | POLLERR))) {
      buf.clear();  // no one has the port open
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      continue;
    }
    // An incomplete frame after a silence (RTU's inter-frame gap, generously) is dropped.
    if (!buf.empty() && now - last_byte > std::chrono::milliseconds(20)) buf.clear();
    while (true) {
      auto len = rtu::request_length(buf);
      if (!len || buf.size() < *len) break;
      std::vector<uint8_t> req(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(*len));
      buf.erase(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(*len));
      std::vector<uint8_t> ans;
      {
        std::lock_guard<std::mutex> l(mu_);
        if (!rtu::crc_ok(req)) {
          ++bad_crc_;
          buf.clear();  // resynchronise on the next frame
          break;
        }
        if (req[0] != opt_.node_id) continue;
        requests_.push_back(req);
        if (drop_ > 0) {
          --drop_;
          continue;
        }
        ans = handle(req);
        if (corrupt_ > 0) {
          --corrupt_;
          ans.back() ^= 0xFF;
        }
      }
      size_t off = 0;
      while (off < ans.size()) {
        const ssize_t w = ::write(master_, ans.data() + off, ans.size() - off);
        if (w <= 0) break;
        off += static_cast<size_t>(w);
      }
    }
  }
}

}  // namespace dq::hw
