// dq rig rohand: read and move an OyMotion ROHand over Modbus-RTU.
#include <chrono>
#include <cstdio>
#include <memory>
#include <thread>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "core/log.h"
#include "hw/rohand.h"

namespace dq::cli {
namespace {

struct HandOpts {
  std::string port, move;
  int node = 2;
  double timeout_ms = 100;
};

void print_state(const hw::RoHandState& s) {
  std::printf("%-15s %8s %9s %10s  %s\n", "joint", "position", "angle deg", "current mA", "status");
  for (int j = 0; j < episode::kHandDof; ++j)
    std::printf("%-15s %8u %9.2f %10u  %s\n", episode::kHandJointNames[j], s.position[j], s.angle_rad[j] * 180 / M_PI,
                s.current_ma[j], hw::rohand_status_name(s.status[j]));
}

int run_hand(const HandOpts& o) {
  hw::RoHandOptions ro;
  ro.node_id = o.node;
  ro.timeout_s = o.timeout_ms / 1000;
  hw::RoHand hand(o.port, ro);
  std::printf("ROHand on %s, node %d, protocol version %d.%d\n", o.port.c_str(), o.node, hand.protocol_version() >> 8,
              hand.protocol_version() & 0xFF);
  if (!o.move.empty()) {
    const auto& r = episode::rohand_default_ranges();
    std::array<double, episode::kHandDof> t;
    for (int j = 0; j < episode::kHandDof; ++j) t[j] = o.move == "fist" ? r[j].bent_rad : r[j].open_rad;
    hand.set_targets(t);
    // Wait until every finger stops (reached, stuck or force/current limited), at most 3 s.
    auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(3)) {
      auto s = hand.read();
      bool moving = false;
      for (auto st : s.status) moving |= st <= 1;
      if (!moving) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  print_state(hand.read());
  return 0;
}

CommandSpec hand_spec() {
  return {"rig rohand",
          "Read (and optionally move) an OyMotion ROHand over Modbus-RTU",
          "Opens PORT at 115200 8N1, reads the protocol version, optionally moves the hand open or to a\n"
          "fist and waits for the fingers to stop, then prints each joint's position, angle, current and\n"
          "status. Any device error is one line naming the port (exit 1).",
          {"dq rig rohand /dev/ttyUSB0", "dq rig rohand /dev/pts/5 --move fist"},
          [](CLI::App& app) {
            auto o = std::make_shared<HandOpts>();
            app.add_option("port", o->port, "Serial port of the hand (e.g. /dev/ttyUSB0)")->required();
            app.add_option("--node", o->node, "Modbus node id")->capture_default_str()->check(CLI::Range(1, 247));
            app.add_option("--timeout-ms", o->timeout_ms, "Answer timeout")->capture_default_str()->check(positive);
            app.add_option("--move", o->move, "Move the hand first: open or fist")->check(CLI::IsMember({"open", "fist"}));
            return [o] { return run_hand(*o); };
          }};
}

DQ_REGISTER_COMMAND(hand_spec());

}  // namespace
}  // namespace dq::cli
