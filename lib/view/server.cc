// The viewer's HTTP server on Boost.Beast (synchronous: one thread accepts, one per connection,
// one request per connection; a reaper shuts down connections past their deadline). The rules
// are view.h's, the same as the teleop server's (hw/xr_server.cc).
#include <sys/socket.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <limits>
#include <map>
#include <regex>
#include <system_error>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <fmt/format.h>

#include "core/error.h"
#include "core/log.h"
#include "view/view.h"

namespace dq::view {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = net::ip::tcp;

namespace {
double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}
// A header value for the log: at most 80 characters, anything unprintable as '?'.
std::string printable(const std::string& v) {
  std::string out;
  for (size_t i = 0; i < v.size() && i < 80; ++i) out += std::isprint(static_cast<unsigned char>(v[i])) ? v[i] : '?';
  if (v.size() > 80) out += fmt::format("... ({} bytes)", v.size());
  return out;
}
// Nothing but this server: scripts, styles, images, media and fetches from 'self' only, no
// framing by anyone.
constexpr const char* kCsp =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; media-src 'self'; "
    "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'";
}  // namespace

struct Server::Impl {
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  std::mutex mu;
  struct Handler {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  std::vector<Handler> handlers;   // finished ones are joined at the next accept
  std::map<int, double> open_fds;  // running handlers' sockets and their deadlines (now_s())
};

Server::Server(std::shared_ptr<const Site> site, const ServerOptions& opt)
    : opt_(opt), site_(std::move(site)), impl_(std::make_unique<Impl>()) {
  try {
    const tcp::endpoint ep(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(opt.port));
    impl_->acceptor.open(ep.protocol());
    impl_->acceptor.set_option(net::socket_base::reuse_address(true));
    impl_->acceptor.bind(ep);
    impl_->acceptor.listen();
    port_ = impl_->acceptor.local_endpoint().port();
  } catch (const std::exception& e) {
    throw Error(fmt::format("127.0.0.1:{}", opt.port), std::string("cannot serve the view page: ") + e.what());
  }
  thread_ = std::thread([this] { serve(); });
  reaper_ = std::thread([this] { reap(); });
}

Server::~Server() {
  stop_ = true;
  try {  // wake the blocking accept
    net::io_context io;
    tcp::socket s(io);
    s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port_)));
  } catch (const std::exception&) {
  }
  if (thread_.joinable()) thread_.join();
  if (reaper_.joinable()) reaper_.join();
  {
    std::lock_guard<std::mutex> lk(impl_->mu);
    for (const auto& [fd, deadline] : impl_->open_fds) ::shutdown(fd, SHUT_RDWR);
  }
  for (auto& h : impl_->handlers)
    if (h.thread.joinable()) h.thread.join();
}

std::string Server::url() const { return fmt::format("http://127.0.0.1:{}/", port_); }

ServerStats Server::stats() const {
  std::lock_guard<std::mutex> lk(mu_);
  return stats_;
}

bool Server::host_ok(const std::string& host_header) const {
  const std::string h = lower(host_header);
  std::vector<std::string> names = {"localhost", "127.0.0.1"};
  for (const auto& n : opt_.hosts) names.push_back(lower(n));
  for (const auto& n : names)
    if (h == n || h == fmt::format("{}:{}", n, port_)) return true;
  return false;
}

bool Server::origin_ok(const std::string& origin) const {
  std::vector<std::string> names = {"localhost", "127.0.0.1"};
  for (const auto& n : opt_.hosts) names.push_back(lower(n));
  const std::string o = lower(origin);
  for (const auto& n : names)
    if (o == fmt::format("http://{}:{}", n, port_)) return true;
  return false;
}

void Server::reap() {
  while (!stop_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const double now = now_s();
    int64_t n = 0;
    {
      std::lock_guard<std::mutex> lk(impl_->mu);
      for (auto& [fd, deadline] : impl_->open_fds)
        if (!(now <= deadline)) {
          ::shutdown(fd, SHUT_RDWR);
          deadline = std::numeric_limits<double>::infinity();  // once
          ++n;
        }
    }
    if (n) {
      std::lock_guard<std::mutex> lk(mu_);
      stats_.timed_out += n;
    }
  }
}

void Server::serve() {
  bool backing_off = false;
  while (!stop_) {
    try {
      auto sock = std::make_unique<tcp::socket>(impl_->ioc);
      boost::system::error_code ec;
      impl_->acceptor.accept(*sock, ec);
      if (stop_) break;
      if (ec) {  // out of descriptors: wait instead of spinning
        if (!backing_off) log::warn("cannot accept a connection ({}); retrying every 100 ms", ec.message());
        backing_off = true;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        continue;
      }
      backing_off = false;
      std::lock_guard<std::mutex> lk(impl_->mu);
      for (auto it = impl_->handlers.begin(); it != impl_->handlers.end();)
        if (it->done->load()) {
          it->thread.join();
          it = impl_->handlers.erase(it);
        } else {
          ++it;
        }
      if (static_cast<int>(impl_->open_fds.size()) >= opt_.max_connections) {
        std::lock_guard<std::mutex> l(mu_);
        ++stats_.refused_busy;
        continue;  // closed as `sock` goes
      }
      const int fd = sock->native_handle();
      impl_->open_fds[fd] = now_s() + opt_.request_timeout_s;
      auto done = std::make_shared<std::atomic<bool>>(false);
      try {
        std::thread th([this, s = std::shared_ptr<tcp::socket>(std::move(sock)), fd, done] {
          handle(s.get(), fd);
          std::lock_guard<std::mutex> l(impl_->mu);
          impl_->open_fds.erase(fd);
          *done = true;
        });
        impl_->handlers.push_back({std::move(th), done});
      } catch (const std::system_error& e) {
        impl_->open_fds.erase(fd);
        log::warn("closed a connection: no thread for it ({})", e.what());
      }
    } catch (const std::exception& e) {
      log::warn("accept loop: {}", e.what());
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
}

void Server::handle(void* p, int fd) {
  auto& sock = *static_cast<tcp::socket*>(p);
  auto count = [&](int64_t ServerStats::*field) {
    std::lock_guard<std::mutex> lk(mu_);
    ++(stats_.*field);
  };
  try {
    beast::flat_buffer buf;
    http::request_parser<http::string_body> parser;
    parser.header_limit(8192);
    parser.body_limit(1024);  // GET only: a body is never read (a POST is answered 405)
    http::read(sock, buf, parser);
    auto req = parser.release();
    count(&ServerStats::requests);
    {
      std::lock_guard<std::mutex> lk(impl_->mu);
      if (impl_->open_fds.count(fd)) impl_->open_fds[fd] = now_s() + opt_.response_timeout_s;
    }
    auto reply = [&](int status, std::string body, const std::string& type, const std::string& range_header,
                     bool range_ok) {
      http::response<http::string_body> res{static_cast<http::status>(status), req.version()};
      res.set(http::field::content_type, type);
      res.set(http::field::cache_control, "no-store");
      res.set("X-Frame-Options", "DENY");
      res.set("Content-Security-Policy", kCsp);
      res.set("X-Content-Type-Options", "nosniff");
      res.set("Referrer-Policy", "no-referrer");
      if (status == 405) res.set(http::field::allow, "GET");
      if (range_ok && status == 200) {
        res.set(http::field::accept_ranges, "bytes");
        std::smatch m;
        static const std::regex re(R"(bytes=(\d{1,15})-(\d{0,15}))");
        if (!body.empty() && std::regex_match(range_header, m, re)) {
          const size_t a = std::stoull(m[1]);
          size_t z = m[2].length() ? std::stoull(m[2]) : body.size() - 1;
          z = std::min(z, body.size() - 1);
          if (a > z) {
            res.result(http::status::range_not_satisfiable);
            res.set(http::field::content_range, fmt::format("bytes */{}", body.size()));
            body.clear();
          } else {
            res.result(http::status::partial_content);
            res.set(http::field::content_range, fmt::format("bytes {}-{}/{}", a, z, body.size()));
            body = body.substr(a, z - a + 1);
          }
        }
      }
      res.keep_alive(false);
      res.body() = std::move(body);
      res.prepare_payload();
      http::write(sock, res);
    };
    const std::string host(req[http::field::host]);
    if (!host_ok(host)) {
      count(&ServerStats::refused_host);
      log::warn("refused a request for host '{}' (not this server: localhost, 127.0.0.1 or --host-name)",
                printable(host));
      reply(403, "wrong host\n", "text/plain", "", false);
      return;
    }
    const std::string origin(req[http::field::origin]);
    if (req.find(http::field::origin) != req.end() && !origin_ok(origin)) {
      count(&ServerStats::refused_origin);
      log::warn("refused a request from origin '{}' (not this server's page)", printable(origin));
      reply(403, "wrong origin\n", "text/plain", "", false);
      return;
    }
    if (req.method() != http::verb::get) {
      count(&ServerStats::refused_method);
      reply(405, "only GET\n", "text/plain", "", false);
      return;
    }
    Response r = site_->get(std::string(req.target()));
    if (r.status == 403) count(&ServerStats::refused_path);
    if (r.status == 404) count(&ServerStats::not_found);
    reply(r.status, std::move(r.body), r.type, std::string(req[http::field::range]), r.range_ok);
  } catch (const std::exception&) {
    // a broken, oversized or timed-out request ends its connection
  }
}

}  // namespace dq::view
