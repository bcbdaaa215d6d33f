// dq rig emulate: a rig device emulated on a pseudo-terminal (today: the ROHand).
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <memory>
#include <thread>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "core/log.h"
#include "hw/rohand.h"
#include "hw/rohand_emulator.h"

namespace dq::cli {
namespace {

std::atomic<bool> g_stop{false};

struct EmuOpts {
  std::string device;
  int node = 2;
  double seconds = 0;
};

int run_emulate(const EmuOpts& o) {
  if (o.device != "rohand")
    throw UsageError("only the rohand emulator exists so far (glove and arm emulators are not built yet)");
  hw::RoHandEmulatorOptions eo;
  eo.node_id = o.node;
  hw::RoHandEmulator emu(eo);
  std::printf("emulated ROHand (node %d) on %s — e.g. dq rig rohand %s --move fist\n", o.node, emu.port().c_str(),
              emu.port().c_str());
  std::fflush(stdout);
  std::signal(SIGINT, [](int) { g_stop = true; });
  std::signal(SIGTERM, [](int) { g_stop = true; });
  auto t0 = std::chrono::steady_clock::now();
  while (!g_stop && (o.seconds <= 0 || std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(o.seconds)))
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  log::info("emulator served {} requests ({} target writes)", emu.requests().size(), emu.target_writes());
  return 0;
}

CommandSpec emulate_spec() {
  return {"rig emulate",
          "Emulate a rig device on a pseudo-terminal (rohand)",
          "Serves the ROHand's Modbus-RTU register map on a new pseudo-terminal whose path it prints:\n"
          "fingers move toward their targets at ROH_FINGER_SPEED, STATUS and ANGLE follow. Runs until\n"
          "Ctrl-C (or --seconds).",
          {"dq rig emulate rohand"},
          [](CLI::App& app) {
            auto o = std::make_shared<EmuOpts>();
            app.add_option("device", o->device, "Device to emulate: rohand")->required();
            app.add_option("--node", o->node, "Modbus node id")->capture_default_str()->check(CLI::Range(1, 247));
            app.add_option("--seconds", o->seconds, "Stop after this long (0: until Ctrl-C)")->capture_default_str()
                ->check(non_negative);
            return [o] { return run_emulate(*o); };
          }};
}

DQ_REGISTER_COMMAND(emulate_spec());

}  // namespace
}  // namespace dq::cli
