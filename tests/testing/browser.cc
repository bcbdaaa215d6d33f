// Implementation of tests/testing/browser.h (Boost.Beast kept out of the tests that include it).
#include "tests/testing/browser.h"

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <regex>
#include <string>
#include <vector>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <fmt/format.h>
#include <gtest/gtest.h>

extern char** environ;

namespace dq::testing {

namespace browser_detail {
namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
}  // namespace browser_detail
using namespace browser_detail;

std::string find_chromium() {
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"})
    if (std::filesystem::exists(p)) return p;
  return "";
}

Browser::Browser(const std::string& exe) {
  int err[2];
  if (pipe(err) != 0) return;
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, err[1], STDERR_FILENO);
  posix_spawn_file_actions_addclose(&fa, err[0]);
  const std::string dir = "--user-data-dir=" + profile.path().string();
  std::vector<std::string> args = {
      exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run", "--remote-debugging-port=0",
      dir, "about:blank"};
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

Browser::~Browser() {
  if (pid > 0) {
    kill(pid, SIGTERM);
    waitpid(pid, nullptr, 0);
  }
}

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

struct DevTools::Impl {
  net::io_context io;
  beast::websocket::stream<tcp::socket> ws{io};
};

DevTools::DevTools(int port, const std::string& path) : impl_(std::make_unique<Impl>()) {
  auto& ws = impl_->ws;
  ws.next_layer().connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  ws.handshake(fmt::format("127.0.0.1:{}", port), path);
}

DevTools::~DevTools() = default;

nlohmann::json DevTools::call(const std::string& method, const nlohmann::json& params) {
  auto& ws = impl_->ws;
  const int id = next_++;
  ws.write(net::buffer(nlohmann::json{{"id", id}, {"method", method}, {"params", params}}.dump()));
  for (;;) {
    beast::flat_buffer b;
    ws.read(b);
    auto j = nlohmann::json::parse(beast::buffers_to_string(b.data()));
    if (j.value("id", -1) == id) return j;
  }
}

// The DevTools session of the browser's first page (the about:blank it opened).
std::string first_page_path(int port) {
  std::string ws_path;
  wait_for(
      [&] {
        const auto list = nlohmann::json::parse(http_get(port, "/json/list"), nullptr, false);
        if (!list.is_array()) return false;
        for (const auto& t : list)
          if (t.value("type", "") == "page") {
            const std::string url = t.value("webSocketDebuggerUrl", "");
            ws_path = url.substr(url.find('/', std::string("ws://").size()));
            return true;
          }
        return false;
      },
      10.0);
  return ws_path;
}

}  // namespace dq::testing
