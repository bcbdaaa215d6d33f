// Test helper: a static file server on 127.0.0.1 (an ephemeral port, its own thread) serving one
// folder over HTTP/1.1 with single byte-range requests, as a browser's media player asks for
// them; for the tests that open files in headless Chromium. (Boost.Beast stays in the .cc.)
#pragma once
#include <filesystem>
#include <memory>
#include <string>

namespace dq::testing {

class StaticServer {
 public:
  explicit StaticServer(std::filesystem::path root);
  ~StaticServer();
  StaticServer(const StaticServer&) = delete;
  StaticServer& operator=(const StaticServer&) = delete;
  int port() const;
  std::string url(const std::string& rel) const;  // http://127.0.0.1:PORT/rel
  int requests() const;                           // requests served so far

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dq::testing
