// Test helper for dq view's page tests: serve a folder (view::Site + view::Server), open it in
// headless Chromium (tests/testing/browser.h), wait for the page to finish drawing, and check what
// every view must satisfy: no error reached the console (console.error, uncaught errors, rejected
// promises, failed loads, CSP violations), the error banner is hidden, the screenshot is not blank.
// Env DQ_VIEW_SHOTS=DIR keeps each screenshot there as <shot>.png.
#pragma once
#include <chrono>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/fs.h"
#include "tests/testing/browser.h"
#include "tests/testing/testing.h"
#include "view/view.h"

namespace dq::view::test {

using nlohmann::json;

// Installed before the page's own script: every console error, uncaught error, rejected promise,
// failed resource load (captured at the window) and CSP violation is kept in window.__errors.
inline const char* kErrorHook = R"JS(
(() => {
  window.__errors = [];
  const keep = (what) => window.__errors.push(String(what));
  const orig = console.error.bind(console);
  console.error = (...a) => { keep(a.join(" ")); orig(...a); };
  window.addEventListener("error", (e) => keep(e.message || ("failed to load " + (e.target && (e.target.src || e.target.href)))), true);
  window.addEventListener("unhandledrejection", (e) => keep("unhandled rejection: " + (e.reason && e.reason.message)));
  document.addEventListener("securitypolicyviolation", (e) => keep("CSP: " + e.violatedDirective + " " + e.blockedURI));
})();
)JS";

// Distinct colours in a canvas (WebGL ones through a 2-D copy: the page keeps their buffer).
inline const char* kCanvasColours = R"JS(
((id) => {
  const c = document.getElementById(id);
  if (!c || !c.width || !c.height) return -1;
  const t = document.createElement("canvas");
  t.width = c.width; t.height = c.height;
  const g = t.getContext("2d");
  g.drawImage(c, 0, 0);
  const d = g.getImageData(0, 0, t.width, t.height).data;
  const seen = new Set();
  for (let i = 0; i < d.length; i += 4) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
  return seen.size;
}))JS";

inline std::string base64_decoded(const std::string& in) {
  std::string out;
  int val = 0, bits = -8;
  for (unsigned char c : in) {
    int d;
    if (c >= 'A' && c <= 'Z') d = c - 'A';
    else if (c >= 'a' && c <= 'z') d = c - 'a' + 26;
    else if (c >= '0' && c <= '9') d = c - '0' + 52;
    else if (c == '+') d = 62;
    else if (c == '/') d = 63;
    else continue;
    val = (val << 6) | d;
    bits += 6;
    if (bits >= 0) {
      out += static_cast<char>((val >> bits) & 0xFF);
      bits -= 8;
    }
  }
  return out;
}

// Opens `dir` in the browser, waits for the page to be drawn, checks the console and the
// screenshot; returns the DevTools session for more checks.
struct Opened {
  std::shared_ptr<const Site> site;
  std::unique_ptr<Server> server;
  std::unique_ptr<testing::Browser> browser;
  std::unique_ptr<testing::DevTools> dt;
  json eval(const std::string& expr) {
    auto r = dt->call("Runtime.evaluate", {{"expression", expr}, {"returnByValue", true}, {"awaitPromise", true}});
    EXPECT_FALSE(r.contains("error")) << r.dump();
    return r["result"]["result"].value("value", json());
  }
  int colours(const std::string& canvas) { return eval(fmt::format("{}('{}')", kCanvasColours, canvas)).get<int>(); }
};
inline std::unique_ptr<Opened> open_in_browser(const stdfs::path& dir, const std::string& shot) {
  auto o = std::make_unique<Opened>();
  o->site = std::make_shared<const Site>(dir);
  o->server = std::make_unique<Server>(o->site);
  const std::string exe = testing::find_chromium();
  EXPECT_FALSE(exe.empty()) << "chromium is not installed (scripts/install-deps.sh installs Debian's chromium)";
  if (exe.empty()) return nullptr;
  o->browser = std::make_unique<testing::Browser>(exe);
  if (o->browser->port <= 0) return nullptr;
  o->dt = std::make_unique<testing::DevTools>(o->browser->port, testing::first_page_path(o->browser->port));
  o->dt->call("Page.enable");
  o->dt->call("Emulation.setDeviceMetricsOverride", {{"width", 1280}, {"height", 900}, {"deviceScaleFactor", 1}, {"mobile", false}});
  o->dt->call("Page.addScriptToEvaluateOnNewDocument", {{"source", kErrorHook}});
  o->dt->call("Page.navigate", {{"url", o->server->url()}});
  const bool ready = testing::wait_for([&] { return o->eval("window.dqReady === true") == json(true); }, 60.0);
  EXPECT_TRUE(ready) << "the page did not finish drawing; errors: " << o->eval("JSON.stringify(window.__errors)").dump();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // images and the cloud settle
  EXPECT_EQ(o->eval("JSON.stringify(window.__errors || ['no hook'])"), json("[]"));
  EXPECT_EQ(o->eval("document.getElementById('error').hidden"), json(true));
  // The screenshot: not blank (many colours, not one).
  auto shot_r = o->dt->call("Page.captureScreenshot", {{"format", "png"}});
  const std::string png = base64_decoded(shot_r["result"].value("data", std::string()));
  const cv::Mat img = cv::imdecode(std::vector<uchar>(png.begin(), png.end()), cv::IMREAD_COLOR);
  EXPECT_EQ(img.cols, 1280);
  if (!img.empty()) {
    cv::Scalar mean, sd;
    cv::meanStdDev(img, mean, sd);
    EXPECT_GT(sd[0] + sd[1] + sd[2], 10.0) << "a blank screenshot";
  }
  if (const char* keep = std::getenv("DQ_VIEW_SHOTS")) fs::atomic_write(stdfs::path(keep) / (shot + ".png"), png);
  return o;
}

}  // namespace dq::view::test
