// Implementation of tests/testing/static_server.h (Boost.Beast kept out of the tests that include it).
#include "tests/testing/static_server.h"

#include <sys/socket.h>
#include <sys/time.h>

#include <atomic>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

namespace dq::testing {

struct StaticServer::Impl {
  explicit Impl(std::filesystem::path root) : root_(std::move(root)) {
    namespace net = boost::asio;
    acceptor_.open(net::ip::tcp::v4());
    acceptor_.set_option(net::socket_base::reuse_address(true));
    acceptor_.bind({net::ip::make_address("127.0.0.1"), 0});
    acceptor_.listen();
    port_ = acceptor_.local_endpoint().port();
    thread_ = std::thread([this] { serve(); });
  }
  ~Impl() {
    stop_ = true;
    // A blocked accept() does not return when another thread closes the acceptor: wake it with
    // a connection of our own, then close.
    boost::system::error_code ec;
    boost::asio::io_context io;
    boost::asio::ip::tcp::socket wake(io);
    wake.connect({boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port_)}, ec);
    thread_.join();
    acceptor_.close(ec);
  }
  void serve() {
    namespace http = boost::beast::http;
    while (!stop_) {
      boost::asio::ip::tcp::socket s(io_);
      boost::system::error_code ec;
      acceptor_.accept(s, ec);
      if (ec || stop_) return;
      // A browser opens connections ahead of need and may leave one idle: give up on it after 1 s.
      const timeval tv{1, 0};
      setsockopt(s.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
      {  // one request per connection (Connection: close), so one thread serves every client
        boost::beast::flat_buffer b;
        http::request<http::string_body> req;
        http::read(s, b, req, ec);
        if (ec) continue;
        ++requests_;
        http::response<http::string_body> res{http::status::ok, req.version()};
        std::string target(req.target());
        if (auto q = target.find('?'); q != std::string::npos) target.resize(q);
        const auto path = root_ / target.substr(1);
        std::ifstream in(path, std::ios::binary);
        if (target.find("..") != std::string::npos || !in) {
          res.result(http::status::not_found);
        } else {
          std::stringstream ss;
          ss << in.rdbuf();
          std::string body = ss.str();
          res.set(http::field::accept_ranges, "bytes");
          std::smatch m;
          const std::string range(req[http::field::range]);
          if (std::regex_match(range, m, std::regex(R"(bytes=(\d+)-(\d*))"))) {
            const size_t a = std::stoull(m[1]);
            size_t z = m[2].length() ? std::stoull(m[2]) : body.size() - 1;
            z = std::min(z, body.size() - 1);
            if (a > z) {
              res.result(http::status::range_not_satisfiable);
              body.clear();
            } else {
              res.result(http::status::partial_content);
              res.set(http::field::content_range,
                      "bytes " + std::to_string(a) + "-" + std::to_string(z) + "/" + std::to_string(body.size()));
              body = body.substr(a, z - a + 1);
            }
          }
          const std::string ext = path.extension().string();
          res.set(http::field::content_type, ext == ".html"  ? "text/html"
                                             : ext == ".mp4" ? "video/mp4"
                                             : ext == ".png" ? "image/png"
                                             : ext == ".js"  ? "text/javascript"
                                                             : "application/octet-stream");
          res.body() = std::move(body);
        }
        res.keep_alive(false);
        res.prepare_payload();
        http::write(s, res, ec);
        s.shutdown(boost::asio::ip::tcp::socket::shutdown_both, ec);
      }
    }
  }

  std::filesystem::path root_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::acceptor acceptor_{io_};
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<int> requests_{0};
  std::thread thread_;
};

StaticServer::StaticServer(std::filesystem::path root) : impl_(std::make_unique<Impl>(std::move(root))) {}
StaticServer::~StaticServer() = default;
int StaticServer::port() const {
  return impl_->port_;
}
std::string StaticServer::url(const std::string& rel) const {
  return "http://127.0.0.1:" + std::to_string(impl_->port_) + "/" + rel;
}
int StaticServer::requests() const {
  return impl_->requests_;
}

}  // namespace dq::testing
