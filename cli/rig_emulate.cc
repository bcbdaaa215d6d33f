// dq rig emulate: a rig device emulated on a pseudo-terminal (the ROHand or the gForce glove).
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
#include "hw/glove_emulator.h"
#include "hw/rohand_emulator.h"

namespace dq::cli {
namespace {

std::atomic<bool> g_stop{false};

struct EmuOpts {
  std::string device, channels;
  int node = 2;
  double seconds = 0, rate = 100;
};

void wait_until_stopped(double seconds) {
  std::signal(SIGINT, [](int) { g_stop = true; });
  std::signal(SIGTERM, [](int) { g_stop = true; });
  auto t0 = std::chrono::steady_clock::now();
  while (!g_stop && (seconds <= 0 || std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(seconds)))
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
}

int run_emulate(const EmuOpts& o) {
  if (o.device == "glove") {
    hw::GloveEmulatorOptions go;
    go.rate_hz = o.rate;
    std::vector<std::array<uint16_t, hw::kGloveChannels>> rows;
    if (!o.channels.empty()) rows = hw::GloveEmulator::load_rows(o.channels);
    hw::GloveEmulator emu(rows, go);
    std::printf("emulated gForce glove at %.0f Hz on %s (%s) — e.g. dq rig calibrate-glove %s --operator me -o me.json\n",
                o.rate, emu.port().c_str(), o.channels.empty() ? "open/close cycle, 4 s" : o.channels.c_str(),
                emu.port().c_str());
    std::fflush(stdout);
    wait_until_stopped(o.seconds);
    log::info("emulator sent {} frames", emu.frames_sent());
    return 0;
  }
  if (!o.channels.empty()) throw UsageError("--channels goes with the glove");
  hw::RoHandEmulatorOptions eo;
  eo.node_id = o.node;
  hw::RoHandEmulator emu(eo);
  std::printf("emulated ROHand (node %d) on %s — e.g. dq rig rohand %s --move fist\n", o.node, emu.port().c_str(),
              emu.port().c_str());
  std::fflush(stdout);
  wait_until_stopped(o.seconds);
  log::info("emulator served {} requests ({} target writes)", emu.requests().size(), emu.target_writes());
  return 0;
}

CommandSpec emulate_spec() {
  return {"rig emulate",
          "Emulate a rig device on a pseudo-terminal (rohand, glove)",
          "Creates a pseudo-terminal, prints its path and serves a device on it until Ctrl-C (or\n"
          "--seconds). rohand: the ROHand's Modbus-RTU register map; fingers move toward their targets at\n"
          "ROH_FINGER_SPEED, STATUS and ANGLE follow. glove: gForce glove frames at --rate Hz, from\n"
          "--channels FILE (one frame per line, 6 raw readings) looped, or an open/close cycle.",
          {"dq rig emulate rohand", "dq rig emulate glove --channels session.csv --rate 100"},
          [](CLI::App& app) {
            auto o = std::make_shared<EmuOpts>();
            app.add_option("device", o->device, "Device to emulate: rohand or glove")
                ->required()
                ->check(CLI::IsMember({"rohand", "glove"}));
            app.add_option("--channels", o->channels, "glove: raw channel readings to stream (looped)");
            app.add_option("--rate", o->rate, "glove: frames per second")->capture_default_str()->check(CLI::Range(1.0, 2000.0));
            app.add_option("--node", o->node, "Modbus node id")->capture_default_str()->check(CLI::Range(1, 247));
            app.add_option("--seconds", o->seconds, "Stop after this long (0: until Ctrl-C)")->capture_default_str()
                ->check(non_negative);
            return [o] { return run_emulate(*o); };
          }};
}

DQ_REGISTER_COMMAND(emulate_spec());

}  // namespace
}  // namespace dq::cli
