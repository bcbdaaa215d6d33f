// Implementation of tests/testing/xr_client.h (Boost.Beast kept out of the tests that include it).
#include "tests/testing/xr_client.h"

#include <cctype>
#include <chrono>
#include <stdexcept>
#include <thread>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace dq::testing {

struct XrClient::Impl {
  boost::asio::io_context io;
  boost::beast::websocket::stream<boost::asio::ip::tcp::socket> ws{io};
};

XrClient::XrClient(int port, const std::string& origin, const std::string& target) : impl_(std::make_unique<Impl>()) {
  auto& ws = impl_->ws;
  namespace http = boost::beast::http;
  ws.next_layer().connect(
      boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  ws.set_option(boost::beast::websocket::stream_base::decorator([origin](boost::beast::websocket::request_type& r) {
    if (!origin.empty()) r.set(http::field::origin, origin);
  }));
  ws.handshake(fmt::format("localhost:{}", port), target);
}

XrClient::~XrClient() = default;

void XrClient::send(const std::string& m) {
  impl_->ws.write(boost::asio::buffer(m));
}

// GET / from the server: the page (status checked by the caller through `status`).
std::string xr_get_page(int port, int* status) {
  namespace http = boost::beast::http;
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket s(io);
  s.connect(
      boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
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
int free_port() {
  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor a(io, boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), 0));
  return a.local_endpoint().port();
}

// POST /pair as the page sends it (its Origin unless `origin` is given): the session credential
// the server answers, or "" if it refused (the HTTP status in *status).
std::string xr_pair(int port, const std::string& code, int* status, std::string origin) {
  namespace http = boost::beast::http;
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket s(io);
  s.connect(
      boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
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
std::unique_ptr<XrClient> connect_paired(int port, const std::string& session) {
  return std::make_unique<XrClient>(port, fmt::format("http://localhost:{}", port), "/ws?session=" + session);
}

}  // namespace dq::testing
