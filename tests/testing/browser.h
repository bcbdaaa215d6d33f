// Test helper: a headless Chromium (Debian's chromium, installed by scripts/install-deps.sh) and a
// DevTools-protocol session on one of its pages, to run a page's own JavaScript with scripted
// browser APIs (e.g. a stand-in for navigator.xr). For the tests that need it; Boost.Beast stays
// in browser.cc.
#pragma once
#include <sys/types.h>

#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "tests/testing/testing.h"
#include "tests/testing/xr_client.h"

namespace dq::testing {

// /usr/bin/chromium (or another known location), "" if none.
std::string find_chromium();

// A browser process; its DevTools endpoint is read from its stderr (a test failure if it does
// not print one within 30 s). Terminated when destroyed.
struct Browser {
  pid_t pid = -1;
  int port = 0;
  TempDir profile{"chromium"};
  explicit Browser(const std::string& exe);
  ~Browser();
  Browser(const Browser&) = delete;
  Browser& operator=(const Browser&) = delete;
};

// The body of GET http://127.0.0.1:port<target>.
std::string http_get(int port, const std::string& target);

// One page's DevTools session: call(method, params) waits for that call's answer.
class DevTools {
 public:
  DevTools(int port, const std::string& path);
  ~DevTools();
  DevTools(const DevTools&) = delete;
  DevTools& operator=(const DevTools&) = delete;
  nlohmann::json call(const std::string& method, const nlohmann::json& params = nlohmann::json::object());

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int next_ = 1;
};

// The DevTools session path of the browser's first page (the about:blank it opened).
std::string first_page_path(int port);

}  // namespace dq::testing
