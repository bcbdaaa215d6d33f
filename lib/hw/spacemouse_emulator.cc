// The emulated spacenavd (spacemouse_emulator.h). Protocol facts from libspnav's proto.h: requests
// and responses are 8 int32 (type, data[7]); a request's type carries the tag 0x7faa0000; the
// protocol change is one int32 (tag | 0x5500 | version) answered in kind; strings come in 24-byte
// chunks with the remaining length in data[6] (bit 16 set on continuation packets); events are 8
// int32: type (0 motion, 1 press, 2 release, 3 device), then the axes and the period, or the button.
#include "hw/spacemouse_emulator.h"

#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::hw {

namespace {
constexpr int32_t kTag = 0x7faa0000, kChangeProto = 0x5500, kDevName = 0x2000;
constexpr int32_t kMotion = 0, kPress = 1, kRelease = 2, kDevice = 3, kDevRemoved = 1;

bool read_all(int fd, void* buf, size_t n) {
  auto* p = static_cast<char*>(buf);
  while (n > 0) {
    const ssize_t r = ::read(fd, p, n);
    if (r <= 0) return false;
    p += r;
    n -= static_cast<size_t>(r);
  }
  return true;
}
bool write_all(int fd, const void* buf, size_t n) {
  const auto* p = static_cast<const char*>(buf);
  while (n > 0) {
    const ssize_t r = ::send(fd, p, n, MSG_NOSIGNAL);
    if (r <= 0) return false;
    p += r;
    n -= static_cast<size_t>(r);
  }
  return true;
}
}  // namespace

SpacenavdEmulator::SpacenavdEmulator(const std::string& device_name) : name_(device_name) {
  char tmpl[] = "/tmp/dq-spnav-XXXXXX";
  if (!::mkdtemp(tmpl)) throw Error("spacenavd emulator", std::string("mkdtemp: ") + std::strerror(errno));
  dir_ = tmpl;
  path_ = dir_ + "/spnav.sock";
  listen_ = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path_.c_str(), sizeof addr.sun_path - 1);
  if (listen_ < 0 || ::bind(listen_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(listen_, 4) != 0)
    throw Error("spacenavd emulator", fmt::format("{}: {}", path_, std::strerror(errno)));
  thread_ = std::thread([this] { serve(); });
}

SpacenavdEmulator::~SpacenavdEmulator() {
  stop();
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

void SpacenavdEmulator::stop() {
  if (stop_.exchange(true)) return;
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> lk(write_mu_);
  if (client_.load() >= 0) ::close(client_.exchange(-1));
  if (listen_ >= 0) ::close(listen_);
  listen_ = -1;
  ::unlink(path_.c_str());
}

void SpacenavdEmulator::serve() {
  while (!stop_.load()) {
    pollfd fds[2] = {{listen_, POLLIN, 0}, {client_.load(), POLLIN, 0}};
    const int nfds = fds[1].fd >= 0 ? 2 : 1;
    if (::poll(fds, nfds, 20) <= 0) continue;
    if (fds[0].revents & POLLIN) {
      const int c = ::accept(listen_, nullptr, nullptr);
      if (c >= 0) {
        std::lock_guard<std::mutex> lk(write_mu_);
        if (client_.load() >= 0) ::close(client_.load());  // the newest client replaces the old one
        proto_ = 0;
        client_ = c;
      }
      continue;
    }
    if (nfds < 2 || !(fds[1].revents & (POLLIN | POLLHUP | POLLERR))) continue;
    const int c = fds[1].fd;
    bool ok = true;
    if (proto_.load() == 0) {  // one int32: a protocol change, or (v0) a float sensitivity
      int32_t msg = 0;
      ok = read_all(c, &msg, sizeof msg);
      if (ok && (msg & 0xffffff00) == (kTag | kChangeProto)) {
        const int32_t v = std::min<int32_t>(msg & 0xff, 1);
        const int32_t reply = kTag | kChangeProto | v;
        std::lock_guard<std::mutex> lk(write_mu_);
        ok = write_all(c, &reply, sizeof reply);
        proto_ = v;
      }
    } else {  // v1 requests: 8 int32
      int32_t rr[8] = {0};
      ok = read_all(c, rr, sizeof rr);
      if (ok && (rr[0] & 0xffff0000) == kTag) {
        std::lock_guard<std::mutex> lk(write_mu_);
        if ((rr[0] & 0xffff) == kDevName) {  // the name in 24-byte chunks
          const int len = static_cast<int>(name_.size());
          int rem = len;
          const char* p = name_.c_str();
          bool first = true;
          do {
            int32_t out[8] = {rr[0]};
            std::memcpy(&out[1], p, static_cast<size_t>(std::min(rem, 24)));
            out[7] = rem | (first ? 0 : 0x10000);
            ok = ok && write_all(c, out, sizeof out);
            p += 24;
            rem -= 24;
            first = false;
          } while (rem > 0);
        } else {
          int32_t out[8] = {rr[0]};  // status 0 (success), no data
          ok = write_all(c, out, sizeof out);
        }
      }
    }
    if (!ok) {
      std::lock_guard<std::mutex> lk(write_mu_);
      if (client_.load() == c) {
        ::close(c);
        client_ = -1;
      }
    }
  }
}

bool SpacenavdEmulator::send(const int32_t (&data)[8]) {
  std::lock_guard<std::mutex> lk(write_mu_);
  const int c = client_.load();
  return c >= 0 && write_all(c, data, sizeof data);
}

bool SpacenavdEmulator::motion(const std::array<int, 6>& a, int period_ms) {
  const int32_t d[8] = {kMotion, a[0], a[1], a[2], a[3], a[4], a[5], period_ms};
  return send(d);
}

bool SpacenavdEmulator::button(int bnum, bool press) {
  const int32_t d[8] = {press ? kPress : kRelease, bnum, 0, 0, 0, 0, 0, 0};
  return send(d);
}

bool SpacenavdEmulator::unplug() {
  const int32_t d[8] = {kDevice, kDevRemoved, 0, 0x200 + 6, 0x046d, 0xc626, 0, 0};
  return send(d);
}

}  // namespace dq::hw
