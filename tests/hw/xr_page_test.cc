// The WebXR teleop page itself (XrServer::page_html's JavaScript), in a real browser: headless
// Chromium (Debian's chromium, installed by scripts/install-deps.sh) opens the served page with a
// scripted stand-in for navigator.xr (a right controller whose grip pose and squeeze follow a
// script), driven through the DevTools protocol. Opened at the pairing URL the server prints, the
// page pairs (the code leaves its address bar) and the server must receive its dq.xr frames with
// those poses, the squeeze as button 1 (the pause), and nothing refused. Opened without the code
// it asks for it, and pairs with the code typed in.
#include "hw/xr_server.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "tests/testing/browser.h"

namespace dq::hw {
namespace {

using testing::Browser;
using testing::DevTools;

// The stand-in for the headset: navigator.xr with one right controller. Frame k (every 20 ms)
// puts the grip at x = 0.001 k, y = 1.2, z = -0.3 (metres, XR space) and holds the squeeze for
// frames 40..69. Installed before the page's own script runs.
const char* kXrStub = R"JS(
(() => {
  let k = 0;
  const buttons = [0, 1, 2, 3, 4, 5].map(() => ({pressed: false, value: 0, touched: false}));
  const src = {handedness: "right", gripSpace: {}, targetRaySpace: {}, gamepad: {buttons, axes: [0, 0, 0, 0]}};
  const frame = {
    getPose: () => ({transform: {position: {x: 0.001 * k, y: 1.2, z: -0.3}, orientation: {x: 0, y: 0, z: 0, w: 1}}}),
  };
  const session = {
    inputSources: [src],
    updateRenderState: () => {},
    requestReferenceSpace: async () => ({}),
    requestAnimationFrame: (cb) => setTimeout(() => {
      k += 1;
      buttons[1].pressed = k >= 40 && k < 70;
      buttons[1].value = buttons[1].pressed ? 1 : 0;
      cb(k * 20, frame);
    }, 20),
  };
  Object.defineProperty(navigator, "xr", {value: {requestSession: async () => session, isSessionSupported: async () => true}});
  window.XRWebGLLayer = function () {};
})();
)JS";

TEST(XrPage, TheServedPageStreamsTheHeadsetsPoseAndPauseInChromium) {
  const std::string exe = testing::find_chromium();
  ASSERT_FALSE(exe.empty()) << "chromium is not installed (scripts/install-deps.sh installs Debian's chromium)";
  XrServer server;
  Browser browser(exe);
  ASSERT_GT(browser.port, 0);
  const std::string ws_path = testing::first_page_path(browser.port);
  ASSERT_FALSE(ws_path.empty());
  DevTools dt(browser.port, ws_path);
  dt.call("Page.enable");
  dt.call("Page.addScriptToEvaluateOnNewDocument", {{"source", kXrStub}});
  dt.call("Page.navigate", {{"url", server.pairing_url()}});
  ASSERT_TRUE(testing::wait_for([&] { return server.connected(); }, 10.0)) << "the page did not connect";
  EXPECT_EQ(server.stats().pairings, 1);
  const auto where = dt.call("Runtime.evaluate", {{"expression", "location.href"}});
  EXPECT_EQ(where.dump().find("pair="), std::string::npos) << where.dump();  // the code left the address bar
  // The operator presses "Start VR" (a user gesture, as WebXR requires).
  const auto r = dt.call("Runtime.evaluate", {{"expression", "document.getElementById('start').click(); 1"}, {"userGesture", true}});
  ASSERT_FALSE(r.contains("error")) << r.dump();
  // Frames arrive; the pose is the stub's, the squeeze is seen pressed and then released.
  bool saw_pause = false, saw_release_after = false;
  double last_x = -1;
  XrFrame f;
  ASSERT_TRUE(testing::wait_for(
      [&] {
        if (!server.latest(&f, nullptr)) return false;
        if (f.button(1)) saw_pause = true;
        else if (saw_pause) saw_release_after = true;
        last_x = f.p.x();
        return saw_release_after && server.stats().frames >= 80;
      },
      15.0))
      << "frames " << server.stats().frames << ", pause seen " << saw_pause;
  EXPECT_GT(last_x, 0.07);  // frame >= 70 of the script
  EXPECT_DOUBLE_EQ(f.p.y(), 1.2);
  EXPECT_DOUBLE_EQ(f.p.z(), -0.3);
  EXPECT_NEAR(f.q.w(), 1.0, 1e-12);
  EXPECT_EQ(f.pressed.size(), 6u);
  const auto st = server.stats();
  EXPECT_EQ(st.refused_origin + st.refused_token + st.refused_second + st.refused_pairing, 0);
  EXPECT_EQ(st.dropped_malformed, 0);
  // The page shows the connection and the pause state.
  const auto text = dt.call("Runtime.evaluate", {{"expression", "document.getElementById('status').textContent"}});
  EXPECT_NE(text.dump().find("connected"), std::string::npos) << text.dump();
}

// The operator opens the bare page (the address typed by hand) and types the code the terminal
// shows: the page asks for it, pairs and connects; a wrong code first is refused and said so.
TEST(XrPage, WithoutTheCodeInItsUrlThePageAsksForIt) {
  const std::string exe = testing::find_chromium();
  ASSERT_FALSE(exe.empty()) << "chromium is not installed (scripts/install-deps.sh installs Debian's chromium)";
  XrServer server;
  Browser browser(exe);
  ASSERT_GT(browser.port, 0);
  const std::string ws_path = testing::first_page_path(browser.port);
  ASSERT_FALSE(ws_path.empty());
  DevTools dt(browser.port, ws_path);
  dt.call("Page.enable");
  dt.call("Page.addScriptToEvaluateOnNewDocument", {{"source", kXrStub}});
  dt.call("Page.navigate", {{"url", server.url()}});
  const auto status = [&] {
    return dt.call("Runtime.evaluate", {{"expression", "document.getElementById('status').textContent"}}).dump();
  };
  ASSERT_TRUE(testing::wait_for([&] { return status().find("not paired") != std::string::npos; }, 10.0)) << status();
  EXPECT_FALSE(server.connected());
  const auto type = [&](const std::string& code) {
    dt.call("Runtime.evaluate", {{"expression", "document.getElementById('code').value = '" + code +
                                                    "'; document.getElementById('pair').click(); 1"},
                                 {"userGesture", true}});
  };
  type("00000-00000");
  ASSERT_TRUE(testing::wait_for([&] { return status().find("wrong pairing code") != std::string::npos; }, 10.0)) << status();
  EXPECT_FALSE(server.connected());
  type(server.pairing_code());
  ASSERT_TRUE(testing::wait_for([&] { return server.connected(); }, 10.0)) << status();
  EXPECT_EQ(server.stats().pairings, 1);
  EXPECT_EQ(server.stats().refused_pairing, 1);
}

}  // namespace
}  // namespace dq::hw
