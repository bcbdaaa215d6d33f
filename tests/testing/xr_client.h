// Test helper: a scripted WebXR controller — a WebSocket client of hw::XrServer (Boost.Beast) on
// 127.0.0.1, as the served page is in the headset — a plain HTTP GET of the page, and a connection
// made as the page makes it (its token, its origin) to a server a dq command starts.
// Header-only: included by the tests that talk to the server (Boost.Beast is heavy).
#pragma once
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

// Waits (up to `seconds`) for a server on `port` to serve its page, then connects as that page
// does: the token it carries, its origin. Throws std::runtime_error if no page came.
inline std::unique_ptr<XrClient> connect_as_page(int port, double seconds = 20.0) {
  std::string page;
  const bool served = wait_for(
      [&] {
        try {
          page = xr_get_page(port);
          return true;
        } catch (const std::exception&) {
          return false;
        }
      },
      seconds);
  const std::string key = "const token = \"";
  const size_t at = page.find(key);
  if (!served || at == std::string::npos) throw std::runtime_error(fmt::format("no teleop page on port {}", port));
  return std::make_unique<XrClient>(port, fmt::format("http://localhost:{}", port), "/ws?token=" + page.substr(at + key.size(), 32));
}

}  // namespace dq::testing
