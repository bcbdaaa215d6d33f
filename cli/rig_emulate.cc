// dq rig emulate: a rig device emulated on a pseudo-terminal (the ROHand or the gForce glove) or
// a socket (the SpaceMouse's spacenavd).
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "core/log.h"
#include "hw/rohand.h"
#include "hw/glove_emulator.h"
#include "hw/rohand_emulator.h"
#include "hw/spacemouse_emulator.h"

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

// The puck's script: rows of x y z rx ry rz [buttons mask] (device counts), one per 1/rate s.
struct PuckRow {
  std::array<int, 6> axes{};
  uint32_t buttons = 0;
};
std::vector<PuckRow> load_puck_rows(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path, "cannot read the SpaceMouse script");
  std::vector<PuckRow> rows;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    PuckRow r;
    for (int& a : r.axes)
      if (!(ss >> a)) throw Error(path, fmt::format("line {}: want x y z rx ry rz [buttons] (integers)", n));
    ss >> r.buttons;
    rows.push_back(r);
  }
  if (rows.empty()) throw Error(path, "no rows (x y z rx ry rz [buttons] per line)");
  return rows;
}

// Without a script: a square in the horizontal plane — the puck pushed at a third of its range
// away, right, toward the operator, left, 1.5 s each with 0.5 s at rest between.
std::vector<PuckRow> square_rows(double rate) {
  std::vector<PuckRow> rows;
  const std::array<std::array<int, 6>, 4> sides = {{{0, 0, 120, 0, 0, 0}, {120, 0, 0, 0, 0, 0}, {0, 0, -120, 0, 0, 0}, {-120, 0, 0, 0, 0, 0}}};
  for (const auto& side : sides) {
    for (int i = 0; i < static_cast<int>(1.5 * rate); ++i) rows.push_back({side, 0});
    for (int i = 0; i < static_cast<int>(0.5 * rate); ++i) rows.push_back({{}, 0});
  }
  return rows;
}

int run_spacemouse(const EmuOpts& o) {
  const auto rows = o.channels.empty() ? square_rows(o.rate) : load_puck_rows(o.channels);
  hw::SpacenavdEmulator emu;
  std::printf("emulated spacenavd on %s (%s at %.0f Hz) — in rig.yaml: spacemouse: {driver: spnav, port: %s}\n",
              emu.socket().c_str(), o.channels.empty() ? "a 4-sided square, 8 s, looped" : o.channels.c_str(), o.rate,
              emu.socket().c_str());
  std::fflush(stdout);
  std::signal(SIGINT, [](int) { g_stop = true; });
  std::signal(SIGTERM, [](int) { g_stop = true; });
  const auto t0 = std::chrono::steady_clock::now();
  const auto period = std::chrono::duration<double>(1.0 / o.rate);
  uint32_t buttons = 0;
  int64_t sent = 0;
  size_t row = 0;  // the script starts from its first row at each new client
  for (size_t k = 0; !g_stop; ++k) {
    if (o.seconds > 0 && std::chrono::steady_clock::now() - t0 > std::chrono::duration<double>(o.seconds)) break;
    std::this_thread::sleep_until(t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(period * static_cast<double>(k)));
    if (!emu.connected()) {  // the script plays while a client listens
      row = 0;
      buttons = 0;
      continue;
    }
    const PuckRow& r = rows[row++ % rows.size()];
    for (int b = 0; b < 32; ++b)
      if ((r.buttons ^ buttons) >> b & 1u) emu.button(b, r.buttons >> b & 1u);
    buttons = r.buttons;
    sent += emu.motion(r.axes, static_cast<int>(1000.0 / o.rate));
  }
  log::info("emulator sent {} motion events", sent);
  return 0;
}

int run_emulate(const EmuOpts& o) {
  if (o.device == "spacemouse") return run_spacemouse(o);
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
          "Emulate a rig device on a pseudo-terminal (rohand, glove) or a socket (spacemouse)",
          "Creates a pseudo-terminal, prints its path and serves a device on it until Ctrl-C (or\n"
          "--seconds). rohand: the ROHand's Modbus-RTU register map; fingers move toward their targets at\n"
          "ROH_FINGER_SPEED, STATUS and ANGLE follow. glove: gForce glove frames at --rate Hz, from\n"
          "--channels FILE (one frame per line, 6 raw readings) looped, or an open/close cycle.\n"
          "spacemouse: a spacenavd on a socket of its own (libspnav's protocol v1), its puck moved at --rate\n"
          "Hz by --channels FILE (x y z rx ry rz [button mask] per line, device counts, looped; from its first\n"
          "row whenever a client connects) or in a square (a third of the range away, right, back, left:\n"
          "1.5 s each).",
          {"dq rig emulate rohand", "dq rig emulate glove --channels session.csv --rate 100", "dq rig emulate spacemouse"},
          [](CLI::App& app) {
            auto o = std::make_shared<EmuOpts>();
            app.add_option("device", o->device, "Device to emulate: rohand, glove or spacemouse")
                ->required()
                ->check(CLI::IsMember({"rohand", "glove", "spacemouse"}));
            app.add_option("--channels", o->channels,
                           "glove: raw channel readings to stream; spacemouse: the puck's script (both looped)");
            app.add_option("--rate", o->rate, "glove: frames per second; spacemouse: script rows per second")->capture_default_str()->check(CLI::Range(1.0, 2000.0));
            app.add_option("--node", o->node, "Modbus node id")->capture_default_str()->check(CLI::Range(1, 247));
            app.add_option("--seconds", o->seconds, "Stop after this long (0: until Ctrl-C)")->capture_default_str()
                ->check(non_negative);
            return [o] { return run_emulate(*o); };
          }};
}

DQ_REGISTER_COMMAND(emulate_spec());

}  // namespace
}  // namespace dq::cli
