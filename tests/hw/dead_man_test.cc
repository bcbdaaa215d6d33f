// The controller's hold-to-run enable (hw/dead_man.h): the rule per frame and age, and the same
// through the WebXR server with a scripted controller — held, released, stale once the frames
// stop, lost after lost_s — and its per-tick read allocating nothing (counting allocators).
#include "hw/dead_man.h"

#include <gtest/gtest.h>

#include <fmt/format.h>

#include "tests/testing/count_allocs.h"
#include "tests/testing/xr_client.h"

namespace dq::hw {
namespace {

XrFrame with_buttons(std::vector<bool> pressed) {
  XrFrame f;
  f.pressed = std::move(pressed);
  return f;
}

TEST(DeadMan, TheRule) {
  const DeadManConfig cfg;  // trigger, 0.1 s stale, 0.5 s lost
  const XrFrame held = with_buttons({true, false}), released = with_buttons({false, true}), none = with_buttons({});
  EXPECT_EQ(dead_man_state(cfg, nullptr, 0), DeadMan::kWaiting);
  EXPECT_EQ(dead_man_state(cfg, &held, 0.02), DeadMan::kHeld);
  EXPECT_EQ(dead_man_state(cfg, &released, 0.02), DeadMan::kReleased);  // the squeeze is not the trigger
  EXPECT_EQ(dead_man_state(cfg, &none, 0.02), DeadMan::kReleased);      // a page without buttons
  EXPECT_EQ(dead_man_state(cfg, &held, 0.1), DeadMan::kStale);
  EXPECT_EQ(dead_man_state(cfg, &held, 0.49), DeadMan::kStale);
  EXPECT_EQ(dead_man_state(cfg, &held, 0.5), DeadMan::kLost);
  EXPECT_EQ(dead_man_state(cfg, &released, 3.0), DeadMan::kLost);
  DeadManConfig squeeze;
  squeeze.button = 1;
  EXPECT_EQ(dead_man_state(squeeze, &released, 0.0), DeadMan::kHeld);
}

std::string msg(bool trigger) {
  return fmt::format(R"({{"v": 1, "t": 0, "pose": [0, 1.2, -0.3, 0, 0, 0, 1], "buttons": [{{"pressed": {}, "value": 0}}]}})",
                     trigger ? "true" : "false");
}

TEST(DeadMan, ThroughTheServer) {
  XrServer server;
  XrDeadMan dm(server);
  EXPECT_EQ(dm.state(), DeadMan::kWaiting);
  {
    const std::string session = testing::xr_pair(server.port(), server.pairing_code());
    testing::XrClient c(server.port(), fmt::format("http://localhost:{}", server.port()), "/ws?session=" + session);
    c.send(msg(true));
    EXPECT_TRUE(testing::wait_for([&] { return dm.state() == DeadMan::kHeld; }));
    c.send(msg(false));
    EXPECT_TRUE(testing::wait_for([&] { return dm.state() == DeadMan::kReleased; }));
    c.send(msg(true));
    EXPECT_TRUE(testing::wait_for([&] { return dm.state() == DeadMan::kHeld; }));
    // Polled every control tick: once it has held a frame, reading the newest allocates nothing.
    testing::allocs::t_control = true;
    testing::allocs::g_window = true;
    for (int i = 0; i < 100; ++i) dm.state();
    testing::allocs::g_window = false;
    testing::allocs::t_control = false;
    EXPECT_EQ(testing::allocs::g_control.load(), 0);
  }  // the controller goes away with the trigger held: stale, then lost
  EXPECT_TRUE(testing::wait_for([&] { return dm.state() == DeadMan::kStale; }, 0.45));
  EXPECT_TRUE(testing::wait_for([&] { return dm.state() == DeadMan::kLost; }, 2.0));
}

}  // namespace
}  // namespace dq::hw
