// The WebXR teleop page itself (XrServer::page_html's JavaScript), in a real browser: headless
// Chromium (Debian's chromium, installed by scripts/install-deps.sh) opens the served page with a
// scripted stand-in for navigator.xr (a right controller whose grip pose and squeeze follow a
// script), driven through the DevTools protocol; the server must receive the page's dq.xr frames
// with those poses, the squeeze as button 1 (the pause), and nothing refused.
#include "hw/xr_server.h"

#include <gtest/gtest.h>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <regex>

#include <boost/beast/http.hpp>
#include <nlohmann/json.hpp>

#include "tests/testing/testing.h"
#include "tests/testing/xr_client.h"

extern char** environ;

namespace dq::hw {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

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

std::string find_chromium() {
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"})
    if (std::filesystem::exists(p)) return p;
  return "";
}

// A browser process; its DevTools endpoint is read from its stderr.
struct Browser {
  pid_t pid = -1;
  int port = 0;
  testing::TempDir profile{"chromium"};
  explicit Browser(const std::string& exe) {
    int err[2];
    if (pipe(err) != 0) return;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, err[1], STDERR_FILENO);
    posix_spawn_file_actions_addclose(&fa, err[0]);
    const std::string dir = "--user-data-dir=" + profile.path().string();
    std::vector<std::string> args = {exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
                                     "--remote-debugging-port=0", dir, "about:blank"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    // The browser's own temporary files (org.chromium.*) go into the profile, removed with it.
    std::vector<std::string> env_s = {"TMPDIR=" + profile.path().string()};
    for (char** e = environ; *e; ++e)
      if (std::string(*e).rfind("TMPDIR=", 0) != 0) env_s.push_back(*e);
    std::vector<char*> envp;
    for (auto& e : env_s) envp.push_back(e.data());
    envp.push_back(nullptr);
    if (posix_spawn(&pid, exe.c_str(), &fa, nullptr, argv.data(), envp.data()) != 0) pid = -1;
    posix_spawn_file_actions_destroy(&fa);
    close(err[1]);
    // "DevTools listening on ws://127.0.0.1:PORT/devtools/browser/..."
    std::string text;
    char buf[512];
    const std::regex re(R"(DevTools listening on ws://[^:]+:(\d+)/)");
    std::smatch m;
    const auto t0 = std::chrono::steady_clock::now();
    while (pid > 0 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(30)) {
      const ssize_t n = read(err[0], buf, sizeof buf);
      if (n <= 0) break;
      text.append(buf, static_cast<size_t>(n));
      if (std::regex_search(text, m, re)) {
        port = std::stoi(m[1]);
        break;
      }
    }
    close(err[0]);  // later output goes nowhere (the browser ignores SIGPIPE on stderr)
    if (port == 0) ADD_FAILURE() << "chromium did not start its DevTools endpoint:\n" << text;
  }
  ~Browser() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      waitpid(pid, nullptr, 0);
    }
  }
};

std::string http_get(int port, const std::string& target) {
  net::io_context io;
  tcp::socket s(io);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, "127.0.0.1");
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  return res.body();
}

// One page's DevTools session: call(method, params) waits for that call's answer.
struct DevTools {
  net::io_context io;
  beast::websocket::stream<tcp::socket> ws{io};
  int next = 1;
  DevTools(int port, const std::string& path) {
    ws.next_layer().connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
    ws.handshake(fmt::format("127.0.0.1:{}", port), path);
  }
  nlohmann::json call(const std::string& method, const nlohmann::json& params = nlohmann::json::object()) {
    const int id = next++;
    ws.write(net::buffer(nlohmann::json{{"id", id}, {"method", method}, {"params", params}}.dump()));
    for (;;) {
      beast::flat_buffer b;
      ws.read(b);
      auto j = nlohmann::json::parse(beast::buffers_to_string(b.data()));
      if (j.value("id", -1) == id) return j;
    }
  }
};

TEST(XrPage, TheServedPageStreamsTheHeadsetsPoseAndPauseInChromium) {
  const std::string exe = find_chromium();
  ASSERT_FALSE(exe.empty()) << "chromium is not installed (scripts/install-deps.sh installs Debian's chromium)";
  XrServer server;
  Browser browser(exe);
  ASSERT_GT(browser.port, 0);
  // The page target the browser opened (about:blank).
  std::string ws_path;
  ASSERT_TRUE(testing::wait_for(
      [&] {
        const auto list = nlohmann::json::parse(http_get(browser.port, "/json/list"), nullptr, false);
        if (!list.is_array()) return false;
        for (const auto& t : list)
          if (t.value("type", "") == "page") {
            const std::string url = t.value("webSocketDebuggerUrl", "");
            ws_path = url.substr(url.find('/', std::string("ws://").size()));
            return true;
          }
        return false;
      },
      10.0));
  DevTools dt(browser.port, ws_path);
  dt.call("Page.enable");
  dt.call("Page.addScriptToEvaluateOnNewDocument", {{"source", kXrStub}});
  dt.call("Page.navigate", {{"url", server.url()}});
  ASSERT_TRUE(testing::wait_for([&] { return server.connected(); }, 10.0)) << "the page did not connect";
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
  EXPECT_EQ(st.refused_origin + st.refused_token + st.refused_second, 0);
  EXPECT_EQ(st.dropped_malformed, 0);
  // The page shows the connection and the pause state.
  const auto text = dt.call("Runtime.evaluate", {{"expression", "document.getElementById('status').textContent"}});
  EXPECT_NE(text.dump().find("connected"), std::string::npos) << text.dump();
}

}  // namespace
}  // namespace dq::hw
