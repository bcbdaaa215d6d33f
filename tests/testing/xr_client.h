// Test helper: a scripted WebXR controller — a WebSocket client of hw::XrServer (Boost.Beast) on
// 127.0.0.1, as the served page is in the headset — a plain HTTP GET of the page, pairing
// (POST /pair with the code the server printed), and a connection made as the paired page makes
// it (its session credential, its origin) to a server a dq command starts.
// Header-only: included by the tests that talk to the server (Boost.Beast is heavy).
#pragma once
#include <cctype>
#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "tests/testing/testing.h"

namespace dq::testing {

struct XrClient {
  boost::asio::io_context io;
  boost::beast::websocket::stream<boost::asio::ip::tcp::socket> ws{io};
  // Connects to ws://127.0.0.1:port<target> sending `origin` (none if empty); throws
  // boost::beast::system_error on a refused handshake.
  XrClient(int port, const std::string& origin, const std::string& target) {
    namespace http = boost::beast::http;
    ws.next_layer().connect(
        boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
    ws.set_option(boost::beast::websocket::stream_base::decorator([origin](boost::beast::websocket::request_type& r) {
      if (!origin.empty()) r.set(http::field::origin, origin);
    }));
    ws.handshake(fmt::format("localhost:{}", port), target);
  }
  void send(const std::string& m) { ws.write(boost::asio::buffer(m)); }
};

// GET / from the server: the page (status checked by the caller through `status`).
inline std::string xr_get_page(int port, int* status = nullptr) {
  namespace http = boost::beast::http;
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket s(io);
  s.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  http::request<http::empty_body> req{http::verb::get, "/", 11};
  req.set(http::field::host, "localhost");
  http::write(s, req);
  boost::beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  if (status) *status = static_cast<int>(res.result_int());
  return res.body();
}


// A TCP port free on 127.0.0.1 now (for a rig file's vr: {port: ...}).
inline int free_port() {
  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor a(io, boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), 0));
  return a.local_endpoint().port();
}

// POST /pair as the page sends it (its Origin unless `origin` is given): the session credential
// the server answers, or "" if it refused (the HTTP status in *status).
inline std::string xr_pair(int port, const std::string& code, int* status = nullptr, std::string origin = "") {
  namespace http = boost::beast::http;
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket s(io);
  s.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  http::request<http::string_body> req{http::verb::post, "/pair", 11};
  req.set(http::field::host, fmt::format("localhost:{}", port));
  req.set(http::field::origin, origin.empty() ? fmt::format("http://localhost:{}", port) : origin);
  req.set(http::field::content_type, "application/json");
  req.body() = nlohmann::json{{"code", code}}.dump();
  req.prepare_payload();
  http::write(s, req);
  boost::beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  if (status) *status = static_cast<int>(res.result_int());
  if (res.result_int() != 200) return "";
  return nlohmann::json::parse(res.body()).value("session", "");
}

// The controller's WebSocket as the paired page opens it: its Origin, its session credential.
inline std::unique_ptr<XrClient> connect_paired(int port, const std::string& session) {
  return std::make_unique<XrClient>(port, fmt::format("http://localhost:{}", port), "/ws?session=" + session);
}

// The newest pairing URL (http://localhost:PORT/#pair=CODE) the dq command running in this
// process (run_dq) has printed on its terminal, waiting up to `seconds` for one; "" if none.
inline std::string pairing_url_on_terminal(int port, double seconds = 20.0) {
  const std::string key = fmt::format("http://localhost:{}/#pair=", port);
  std::string url;
  wait_for(
      [&] {
        const std::string err = run_dq_stderr_so_far();
        const size_t at = err.rfind(key);
        if (at == std::string::npos) return false;
        size_t end = at + key.size();
        while (end < err.size() && (std::isalnum(static_cast<unsigned char>(err[end])) || err[end] == '-')) ++end;
        url = err.substr(at, end - at);
        return true;
      },
      seconds);
  return url;
}

// Connects to the server of the dq command running in this process as the operator's page
// does: with *session if it holds one (the page reconnecting), else paired first with the code
// its terminal shows (the session then kept in *session). Throws std::runtime_error if no
// pairing URL was printed or pairing was refused.
inline std::unique_ptr<XrClient> connect_as_page(int port, std::string* session = nullptr, double seconds = 20.0) {
  std::string mine;
  if (!session) session = &mine;
  if (session->empty()) {
    const std::string url = pairing_url_on_terminal(port, seconds);
    if (url.empty()) throw std::runtime_error(fmt::format("no pairing URL for port {} on the terminal", port));
    int status = 0;
    *session = xr_pair(port, url.substr(url.find("#pair=") + 6), &status);
    if (session->empty()) throw std::runtime_error(fmt::format("pairing on port {} refused (HTTP {})", port, status));
  }
  return connect_paired(port, *session);
}

}  // namespace dq::testing
