// dq rig calibrate-glove: record an operator's open hand and fist with the gForce glove.
#include <chrono>
#include <cstdio>
#include <memory>
#include <thread>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "core/log.h"
#include "hw/glove.h"

namespace dq::cli {
namespace {

struct Opts {
  std::string port, operator_name, out;
  double seconds = 3, prepare = 2;
};

std::vector<hw::GloveFrame> record(hw::Glove& glove, const char* pose, const Opts& o) {
  std::printf("%s and hold it...\n", pose);
  std::fflush(stdout);
  // Let the operator get there; frames meanwhile are read and dropped (the port keeps no backlog).
  hw::GloveFrame f;
  auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(o.prepare)) glove.read(&f, 0.1);
  std::vector<hw::GloveFrame> frames;
  t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(o.seconds))
    if (glove.read(&f, 0.5)) frames.push_back(f);
  if (frames.empty()) throw Error(o.port, fmt::format("no glove frames in {:.1f} s (is the glove on and streaming?)", o.seconds));
  std::printf("  %zu frames\n", frames.size());
  return frames;
}

int run(const Opts& o) {
  hw::Glove glove(o.port);
  auto open = record(glove, "Open your hand fully", o);
  auto fist = record(glove, "Make a fist", o);
  auto cal = hw::GloveCalibration::from_samples(open, fist, o.operator_name);
  cal.save(o.out);
  std::printf("%-15s %8s %8s\n", "channel", "open", "fist");
  for (int k = 0; k < hw::kGloveChannels; ++k)
    std::printf("%-15s %8.0f %8.0f\n", episode::kHandJointNames[k], cal.open[k], cal.fist[k]);
  log::info("wrote {} (operator {}); {} frames with a bad LRC were skipped", o.out, o.operator_name,
            glove.parser().bad_lrc());
  return 0;
}

CommandSpec spec() {
  return {"rig calibrate-glove",
          "Calibrate the gForce glove for one operator (open hand, fist)",
          "Reads the glove on PORT (115200 8N1): asks for an open hand, waits --prepare seconds, records\n"
          "--seconds of frames; the same for a fist. Each channel's median raw value in both poses goes\n"
          "to OUT (JSON, written atomically); a finger whose readings did not change is refused, so\n"
          "recalibrate rather than teleoperate with a dead channel.",
          {"dq rig calibrate-glove /dev/ttyACM0 --operator alice -o calib/glove_alice.json"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("port", o->port, "Serial port of the glove (e.g. /dev/ttyACM0)")->required();
            app.add_option("--operator", o->operator_name, "Operator's name (recorded in the file)")->required();
            app.add_option("-o,--out", o->out, "Calibration file to write")->required();
            app.add_option("--seconds", o->seconds, "Recording per pose")->capture_default_str()->check(positive);
            app.add_option("--prepare", o->prepare, "Time to reach each pose")->capture_default_str()->check(non_negative);
            return [o] { return run(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
