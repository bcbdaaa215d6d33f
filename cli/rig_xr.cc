// dq rig xr: serve the WebXR teleop page and show what the controller would command.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <memory>
#include <thread>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "hw/xr_server.h"
#include "hw/xr_teleop.h"

namespace dq::cli {
namespace {

std::atomic<bool> g_stop{false};

struct XrOpts {
  int port = 8443;
  double seconds = 0, scale = 1.0;
};


int run_xr(const XrOpts& o) {
  hw::XrServerOptions so;
  so.port = o.port;
  hw::XrServer server(so);
  hw::XrTeleopConfig tc;
  tc.scale = o.scale;
  const Eigen::Vector3d start(0.5, 0.0, 0.3);  // a nominal TCP: no arm is driven here
  hw::XrTeleop tele(tc, start, Eigen::Matrix3d::Identity());
  std::printf("teleop page on %s (127.0.0.1 only). On the Quest: adb reverse tcp:%d tcp:%d, then open the pairing\n"
              "URL printed above (single use), or that page and enter the code.\n"
              "No arm is driven: the target below is what the controller would command from (0.5, 0, 0.3).\n",
              server.url().c_str(), server.port(), server.port());
  std::fflush(stdout);
  std::signal(SIGINT, [](int) { g_stop = true; });
  std::signal(SIGTERM, [](int) { g_stop = true; });
  const double t0 = hw::xr_clock_s(), dt = 0.1;  // 10 Hz, the control rate
  hw::HandRetargeter retarget;  // hand tracking -> ROHand joints, when the page sends a hand
  std::array<double, episode::kHandDof> hand_q{};
  bool have_hand = false;
  double last_print = t0, last_seen = -1;
  while (!g_stop && (o.seconds <= 0 || hw::xr_clock_s() - t0 < o.seconds)) {
    std::this_thread::sleep_for(std::chrono::duration<double>(dt));
    hw::XrFrame f;
    double at = 0;
    if (server.latest(&f, &at) && at != last_seen) {
      tele.on_frame(f, at);
      last_seen = at;
      if (f.hand) {
        try {
          hand_q = retarget.retarget(*f.hand).q;
          have_hand = true;
        } catch (const Error&) {  // a frame that cannot be a hand: start afresh
          retarget.reset();
          have_hand = false;
        }
      }
    }
    tele.update(hw::xr_clock_s(), dt);
    if (tele.state() == hw::XrTeleop::State::kLost) tele.reset(start, Eigen::Matrix3d::Identity());
    if (hw::xr_clock_s() - last_print >= 1.0) {
      last_print = hw::xr_clock_s();
      const auto st = server.stats();
      const auto& p = tele.target_position();
      std::printf("%s, %lld frames, state %s, target %.3f %.3f %.3f; refused %lld origin / %lld unpaired / %lld second, "
                  "dropped %lld malformed / %lld flood\n",
                  server.connected() ? "connected" : "no controller", static_cast<long long>(st.frames),
                  hw::xr_state_name(tele.state()), p.x(), p.y(), p.z(), static_cast<long long>(st.refused_origin),
                  static_cast<long long>(st.refused_token), static_cast<long long>(st.refused_second),
                  static_cast<long long>(st.dropped_malformed), static_cast<long long>(st.dropped_flood));
      if (have_hand)
        std::printf("  hand tracking -> ROHand joints (rad): %.2f %.2f %.2f %.2f %.2f %.2f\n", hand_q[0], hand_q[1],
                    hand_q[2], hand_q[3], hand_q[4], hand_q[5]);
      std::fflush(stdout);
    }
  }
  return 0;
}

CommandSpec xr_spec() {
  return {"rig xr",
          "Serve the WebXR teleop page and show what the controller would command",
          "Serves the teleop page and its WebSocket on 127.0.0.1:PORT (lib/hw/xr_server.h) and prints a\n"
          "one-time pairing URL, http://localhost:PORT/#pair=CODE, and the code: open it on the headset (or\n"
          "the page, and type the code); the page exchanges it once for the session credential that alone\n"
          "opens the controller stream (the code expires after 5 min, is replaced after 5 wrong tries, and a\n"
          "new one is printed after each pairing). Origin and Host checked, one controller at a time, size\n"
          "and rate limits. It runs the controller -> TCP\n"
          "mapping (lib/hw/xr_teleop.h: pause clutch on the squeeze button, rate and workspace limits) at\n"
          "10 Hz from a nominal TCP, printing the connection, frames, state and target every second. No arm\n"
          "is driven: this checks the headset, the page and the mapping before a recording.",
          {"dq rig xr", "dq rig xr --port 9000 --scale 0.5"},
          [](CLI::App& app) {
            auto o = std::make_shared<XrOpts>();
            app.add_option("--port", o->port, "TCP port on 127.0.0.1")->capture_default_str()->check(CLI::Range(1, 65535));
            app.add_option("--scale", o->scale, "Arm motion per controller motion")->capture_default_str()->check(positive);
            app.add_option("--seconds", o->seconds, "Stop after this long (0: until Ctrl-C)")->capture_default_str();
            return [o] { return run_xr(*o); };
          }};
}

DQ_REGISTER_COMMAND(xr_spec());

}  // namespace
}  // namespace dq::cli
