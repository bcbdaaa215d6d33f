// dq rig check: connect to every device of a rig file and report what answers.
#include <cstdio>
#include <memory>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "hw/rig.h"

namespace dq::cli {
namespace {

struct CheckOpts {
  std::string rig;
  double seconds = 0.5;
};

int run_check(const CheckOpts& o) {
  const hw::Rig rig = hw::load_rig(o.rig);
  hw::CheckOptions co;
  co.seconds = o.seconds;
  const auto st = hw::check_rig(rig, co);
  std::printf("%-20s %-10s %-16s %9s  %-6s %s\n", "device", "driver", "port", "rate Hz", "status", "detail");
  for (const auto& s : st)
    std::printf("%-20s %-10s %-16s %9.1f  %-6s %s\n", s.device.c_str(), s.driver.c_str(), s.port.c_str(), s.rate_hz,
                s.ok ? "ok" : "FAILED", s.detail.c_str());
  for (const auto& s : st)
    if (!s.ok) throw Error(o.rig, fmt::format("{} ({} on {}): {}", s.device, s.driver, s.port, s.detail));
  return 0;
}

CommandSpec check_spec() {
  return {"rig check",
          "Connect to every device of a rig file and report what answers",
          "Reads RIG (rig.yaml: backend, calibration, control_hz, sim, arm, hand, glove, vr, cameras; see\n"
          "lib/hw/rig.h), opens every device it names, reads its state for --seconds and prints a table:\n"
          "device, driver, port, the rate measured, status and what was read. Exits 1 naming the first\n"
          "device that failed. Drivers in this build: the sim cell, the ROHand (Modbus-RTU) and the gForce\n"
          "glove; the Flexiv arm, RealSense cameras and WebXR controller are reported as missing drivers.",
          {"dq rig check rig.yaml", "dq rig check rig.yaml --seconds 2"},
          [](CLI::App& app) {
            auto o = std::make_shared<CheckOpts>();
            app.add_option("rig", o->rig, "Rig file (rig.yaml)")->required();
            app.add_option("--seconds", o->seconds, "How long each device is read")->capture_default_str()->check(positive);
            return [o] { return run_check(*o); };
          }};
}

DQ_REGISTER_COMMAND(check_spec());

}  // namespace
}  // namespace dq::cli
