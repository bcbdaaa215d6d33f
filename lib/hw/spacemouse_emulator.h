// dq/hw: an emulated spacenavd — the SpaceMouse daemon's AF_UNIX protocol as libspnav speaks it —
// for tests and for trying the SpaceMouse input without the device (dq rig emulate spacemouse).
//
// It listens on a socket of its own (socket(); give it to SpaceMouse or a rig's
// spacemouse: {port: ...}), answers libspnav's protocol-change request (v1) and its v1 requests
// (the device name; every other request with status 0), and sends what the caller scripts: motion
// events (x, y, z, rx, ry, rz in device counts, and the period), button presses and releases, a
// device-removed event (the SpaceMouse unplugged), or it stops (the daemon gone: the connection
// closes). One client at a time, as a dq process has one libspnav connection.
#pragma once
#include <array>
#include <atomic>
#include <mutex>
#include <string>
#include <thread>

namespace dq::hw {

class SpacenavdEmulator {
 public:
  explicit SpacenavdEmulator(const std::string& device_name = "SpaceNavigator (dq emulated)");
  ~SpacenavdEmulator();  // stop()
  SpacenavdEmulator(const SpacenavdEmulator&) = delete;
  SpacenavdEmulator& operator=(const SpacenavdEmulator&) = delete;

  const std::string& socket() const { return path_; }
  bool connected() const { return client_.load() >= 0; }
  int protocol() const { return proto_.load(); }  // the connected client's (0 before its request)

  // To the connected client (nothing without one); false if none or the write failed.
  bool motion(const std::array<int, 6>& axes, int period_ms = 16);
  bool button(int bnum, bool press);
  bool unplug();  // a device-removed event (protocol v1)
  void stop();    // closes the client and the socket, as a daemon that exits

 private:
  void serve();
  bool send(const int32_t (&data)[8]);
  std::string name_, dir_, path_;
  int listen_ = -1;
  std::atomic<int> client_{-1}, proto_{0};
  std::atomic<bool> stop_{false};
  std::mutex write_mu_;
  std::thread thread_;
};

}  // namespace dq::hw
