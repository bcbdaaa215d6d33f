// The WebXR server on Boost.Beast (synchronous: one thread accepts, one per connection).
#include "hw/xr_server.h"

#include <sys/socket.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <limits>
#include <map>
#include <random>
#include <system_error>
#include <vector>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/log.h"

namespace dq::hw {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

double xr_clock_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

namespace {
std::string random_token() {
  std::random_device rd;
  std::string t;
  for (int i = 0; i < 4; ++i) t += fmt::format("{:08x}", rd());
  return t;
}
// A pairing code: 10 symbols of Crockford's base32 (no I, L, O, U), 50 bits, 5 bits of
// random_device per symbol (32 divides 2^32: unbiased).
constexpr const char* kCodeAlphabet = "0123456789ABCDEFGHJKMNPQRSTVWXYZ";
constexpr size_t kCodeLength = 10;
std::string random_code() {
  std::random_device rd;
  std::string c;
  while (c.size() < kCodeLength) c += kCodeAlphabet[rd() & 31u];
  return c;
}
std::string shown_code(const std::string& c) { return c.substr(0, 5) + "-" + c.substr(5); }
// A code as typed: case, dashes and spaces ignored, O read as 0 and I / L as 1 (Crockford's
// rule). At most 32 characters looked at.
std::string normalised_code(const std::string& typed) {
  std::string c;
  for (size_t i = 0; i < typed.size() && i < 32; ++i) {
    char ch = static_cast<char>(std::toupper(static_cast<unsigned char>(typed[i])));
    if (ch == '-' || ch == ' ') continue;
    if (ch == 'O') ch = '0';
    if (ch == 'I' || ch == 'L') ch = '1';
    c += ch;
  }
  return c;
}
// Constant-time comparison (a code or credential must not leak through timing).
bool same(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char d = 0;
  for (size_t i = 0; i < a.size(); ++i) d |= static_cast<unsigned char>(a[i] ^ b[i]);
  return d == 0;
}
// A header value for the log: at most 80 characters, anything unprintable as '?'.
std::string printable(const std::string& v) {
  std::string out;
  for (size_t i = 0; i < v.size() && i < 80; ++i) out += std::isprint(static_cast<unsigned char>(v[i])) ? v[i] : '?';
  if (v.size() > 80) out += fmt::format("... ({} bytes)", v.size());
  return out;
}
bool is_keepalive(const std::string& text) {
  if (text.size() > 64) return false;
  try {
    const auto j = nlohmann::json::parse(text);
    return j.is_object() && j.size() == 2 && j.contains("v") && j["v"] == 1 && j.contains("keepalive") &&
           j["keepalive"] == true;
  } catch (const nlohmann::json::exception&) {
    return false;
  }
}
std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}
std::string query_value(const std::string& target, const std::string& key) {
  const auto q = target.find('?');
  if (q == std::string::npos) return "";
  size_t i = q + 1;
  while (i < target.size()) {
    size_t e = target.find('&', i);
    if (e == std::string::npos) e = target.size();
    const std::string kv = target.substr(i, e - i);
    if (kv.rfind(key + "=", 0) == 0) return kv.substr(key.size() + 1);
    i = e + 1;
  }
  return "";
}
}  // namespace

struct XrServer::Impl {
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  std::mutex mu;
  struct Handler {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  std::vector<Handler> handlers;  // finished ones are joined at the next accept
  // Sockets of running handlers (shut down on stop) and the time (xr_clock_s()) by which each must
  // have made progress: the reaper shuts down those past it.
  std::map<int, double> open_fds;
  int controller_fd = -1;  // the controller's socket while it is connected (closed on a new pairing)
};

XrServer::XrServer(const XrServerOptions& opt) : opt_(opt), impl_(std::make_unique<Impl>()) {
  try {
    const tcp::endpoint ep(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(opt.port));
    impl_->acceptor.open(ep.protocol());
    impl_->acceptor.set_option(net::socket_base::reuse_address(true));
    impl_->acceptor.bind(ep);
    impl_->acceptor.listen();
    port_ = impl_->acceptor.local_endpoint().port();
  } catch (const std::exception& e) {
    throw Error(fmt::format("127.0.0.1:{}", opt.port), std::string("cannot serve the teleop page: ") + e.what());
  }
  std::string line;
  {
    std::lock_guard<std::mutex> lk(mu_);
    line = issue_code_locked(xr_clock_s());
  }
  announce(line);
  thread_ = std::thread([this] { serve(); });
  reaper_ = std::thread([this] { reap(); });
}

XrServer::~XrServer() {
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
    for (const auto& [fd, deadline] : impl_->open_fds) ::shutdown(fd, SHUT_RDWR);  // unblocks their reads
  }
  for (auto& h : impl_->handlers)
    if (h.thread.joinable()) h.thread.join();
}

bool XrServer::host_ok(const std::string& host_header) const {
  const std::string h = lower(host_header);
  std::vector<std::string> names = {"localhost", "127.0.0.1"};
  for (const auto& n : opt_.hosts) names.push_back(lower(n));
  for (const auto& n : names)
    if (h == n || h == fmt::format("{}:{}", n, port_)) return true;
  return false;
}

bool XrServer::origin_ok(const std::string& origin) const {
  return origin == fmt::format("http://localhost:{}", port_) || origin == fmt::format("http://127.0.0.1:{}", port_);
}

std::string XrServer::url() const { return fmt::format("http://localhost:{}/", port_); }

std::string XrServer::pairing_code() const {
  std::lock_guard<std::mutex> lk(mu_);
  return shown_code(code_);
}

std::string XrServer::pairing_url() const { return url() + "#pair=" + pairing_code(); }

bool XrServer::paired() const {
  std::lock_guard<std::mutex> lk(mu_);
  return !session_.empty();
}

std::string XrServer::issue_code_locked(double now) {
  code_ = random_code();
  code_expires_ = now + opt_.pair_ttl_s;
  code_failures_ = 0;
  ++stats_.pair_codes;
  const std::string valid = opt_.pair_ttl_s >= 120 ? fmt::format("{:.0f} min", opt_.pair_ttl_s / 60)
                                                   : fmt::format("{:.1f} s", opt_.pair_ttl_s);
  return fmt::format("teleop pairing: on the headset open {}#pair={} (or open {} and enter the code {}); "
                     "single use, valid {}",
                     url(), shown_code(code_), url(), shown_code(code_), valid);
}

// The pairing line goes to the terminal whatever the verbosity (the operator needs it).
void XrServer::announce(const std::string& line) const { log::write_info(line); }

int XrServer::pair(const std::string& body, std::string* answer) {
  std::string typed;
  try {
    const auto j = nlohmann::json::parse(body);
    if (j.is_object() && j.contains("code") && j["code"].is_string()) typed = j["code"].get<std::string>();
  } catch (const nlohmann::json::exception&) {
  }
  const std::string code = normalised_code(typed);
  const double now = xr_clock_s();
  std::string line;
  int status = 403;
  {
    std::lock_guard<std::mutex> lk(mu_);
    if (now < locked_until_) {
      ++stats_.refused_pairing;
      *answer = R"({"error": "too many wrong codes: wait a few seconds and enter the new code the dq terminal shows"})";
      return 429;
    }
    const bool right = same(code, code_);  // constant time; the length is not secret
    if (!(now <= code_expires_)) {
      ++stats_.refused_pairing;
      line = "teleop pairing: the code expired. " + issue_code_locked(now);
      *answer = R"({"error": "the pairing code expired: enter the new one the dq terminal shows"})";
    } else if (!right) {
      ++stats_.refused_pairing;
      if (++code_failures_ >= opt_.max_pair_failures) {
        line = fmt::format("teleop pairing: {} wrong codes, pairing refused for {:.1f} s and the code replaced. ",
                           code_failures_, opt_.pair_lockout_s) + issue_code_locked(now);
        locked_until_ = now + opt_.pair_lockout_s;
      }
      *answer = R"({"error": "wrong pairing code: enter the code the dq terminal shows"})";
    } else {
      session_ = random_token();
      ++stats_.pairings;
      status = 200;
      line = "teleop pairing: a headset page is paired (pairing again replaces it). " + issue_code_locked(now);
      *answer = nlohmann::json{{"session", session_}}.dump();
    }
  }
  if (status == 200) {  // the previous page's credential is revoked: its connection too
    std::lock_guard<std::mutex> lk(impl_->mu);
    if (impl_->controller_fd >= 0) ::shutdown(impl_->controller_fd, SHUT_RDWR);
  }
  if (!line.empty()) announce(line);
  if (status != 200) log::warn("teleop: refused a pairing attempt (wrong, expired or locked out)");
  return status;
}

bool XrServer::latest(XrFrame* f, double* received_s) const {
  std::lock_guard<std::mutex> lk(mu_);
  if (latest_s_ < 0) return false;
  *f = latest_;
  if (received_s) *received_s = latest_s_;
  return true;
}

XrServerStats XrServer::stats() const {
  std::lock_guard<std::mutex> lk(mu_);
  return stats_;
}

void XrServer::set_deadline(int fd, double t) {
  std::lock_guard<std::mutex> lk(impl_->mu);
  auto it = impl_->open_fds.find(fd);
  if (it != impl_->open_fds.end()) it->second = t;
}

// Every 20 ms: a connection past its deadline is shut down (its handler's blocking read then
// fails and the handler ends, freeing its thread and, for the controller, the slot).
void XrServer::reap() {
  while (!stop_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const double now = xr_clock_s();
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
    // The newest message of a burst beyond the rate limit (a released trigger after a stall):
    // taken once the rate allows, so a burst never ends on a dropped frame.
    std::string held;
    double held_at = 0;
    {
      std::lock_guard<std::mutex> lk(mu_);
      if (!held_text_.empty() && now - latest_s_ >= 1.0 / opt_.max_rate_hz) {
        held.swap(held_text_);
        held_at = held_s_;
      }
    }
    if (held.empty()) continue;
    try {
      XrFrame f = parse_xr_message(held, opt_.max_message);
      std::lock_guard<std::mutex> lk(mu_);
      if (held_at >= latest_s_) {  // still the newest
        latest_ = std::move(f);
        latest_s_ = held_at;
        ++stats_.frames_late;
      }
    } catch (const Error&) {
      std::lock_guard<std::mutex> lk(mu_);
      ++stats_.dropped_malformed;
    }
  }
}

void XrServer::serve() {
  bool backing_off = false;
  while (!stop_) {
    try {
      auto sock = std::make_unique<tcp::socket>(impl_->ioc);
      boost::system::error_code ec;
      impl_->acceptor.accept(*sock, ec);
      if (stop_) break;
      if (ec) {
        // Out of descriptors (EMFILE / ENFILE) or memory: the pending connection stays queued and
        // accept would fail again at once — wait instead of spinning.
        {
          std::lock_guard<std::mutex> lk(mu_);
          ++stats_.accept_backoffs;
        }
        if (!backing_off) log::warn("teleop: cannot accept a connection ({}); retrying every 100 ms", ec.message());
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
      impl_->open_fds[fd] = xr_clock_s() + opt_.handshake_timeout_s;
      auto done = std::make_shared<std::atomic<bool>>(false);
      try {
        std::thread th([this, s = std::shared_ptr<tcp::socket>(std::move(sock)), fd, done] {
          handle(s.get());
          std::lock_guard<std::mutex> l(impl_->mu);
          impl_->open_fds.erase(fd);  // the socket is closed after this (s released with the lambda)
          *done = true;
        });
        impl_->handlers.push_back({std::move(th), done});
      } catch (const std::system_error& e) {  // no thread (resource limits): this connection is closed
        impl_->open_fds.erase(fd);
        {
          std::lock_guard<std::mutex> l(mu_);
          ++stats_.thread_failures;
        }
        log::warn("teleop: closed a connection: no thread for it ({})", e.what());
      }
    } catch (const std::exception& e) {  // never let the accept loop end (or abort) the process
      log::warn("teleop: accept loop: {}", e.what());
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
}

namespace {

// One HTTP request from the socket (header and body limited).
http::request<http::string_body> read_request(tcp::socket& sock) {
  beast::flat_buffer buf;
  http::request_parser<http::string_body> parser;
  parser.header_limit(8192);
  parser.body_limit(256);  // POST /pair's {"code": ...}; nothing else has a body
  http::read(sock, buf, parser);
  return parser.release();
}

// The answer to a request (HTTP `version`): not cached, not framed by other sites, and the
// connection closed after it.
void send_reply(tcp::socket& sock, unsigned version, http::status st, const std::string& body, const char* type) {
  http::response<http::string_body> res{st, version};
  res.set(http::field::content_type, type);
  res.set(http::field::cache_control, "no-store");
  res.set("X-Frame-Options", "DENY");  // no other site frames the page (and takes the slot)
  res.set("Content-Security-Policy", "frame-ancestors 'none'");
  res.set("X-Content-Type-Options", "nosniff");
  res.set("Referrer-Policy", "no-referrer");
  res.keep_alive(false);
  res.body() = body;
  res.prepare_payload();
  http::write(sock, res);
}

}  // namespace

void XrServer::count(int64_t XrServerStats::*field) {
  std::lock_guard<std::mutex> lk(mu_);
  ++(stats_.*field);
}

void XrServer::handle(void* p) {
  auto& sock = *static_cast<tcp::socket*>(p);
  try {
    const http::request<http::string_body> req = read_request(sock);
    auto reply = [&](http::status st, const std::string& body, const char* type) {
      send_reply(sock, req.version(), st, body, type);
    };
    const std::string target(req.target());
    const std::string host(req[http::field::host]);
    if (!host_ok(host)) {
      count(&XrServerStats::refused_host);
      log::warn("teleop: refused a request for host '{}' (not this server: localhost, 127.0.0.1 or the rig's vr.hosts)",
                printable(host));
      reply(http::status::forbidden, "wrong host\n", "text/plain");
      return;
    }
    const std::string origin(req[http::field::origin]);
    if (!websocket::is_upgrade(req)) {
      if (req.method() == http::verb::get && (target == "/" || target == "/index.html")) {
        count(&XrServerStats::pages);
        reply(http::status::ok, page_html(port_), "text/html; charset=utf-8");
      } else if (req.method() == http::verb::post && target == "/pair") {
        if (!origin_ok(origin)) {  // another site's page cannot spend the operator's attempts
          count(&XrServerStats::refused_origin);
          log::warn("teleop: refused a pairing attempt from origin '{}' (not this server's page)", printable(origin));
          reply(http::status::forbidden, R"({"error": "wrong origin"})", "application/json");
          return;
        }
        std::string answer;
        const int st = pair(req.body(), &answer);
        reply(static_cast<http::status>(st), answer, "application/json");
      } else {
        reply(http::status::not_found, "not found\n", "text/plain");
      }
      return;
    }
    if (!origin_ok(origin)) {
      count(&XrServerStats::refused_origin);
      log::warn("teleop: refused a WebSocket from origin '{}' (not this server's page)", printable(origin));
      reply(http::status::forbidden, "wrong origin\n", "text/plain");
      return;
    }
    std::string session;
    {
      std::lock_guard<std::mutex> lk(mu_);
      session = session_;
    }
    if (target.rfind("/ws", 0) != 0 || session.empty() || !same(query_value(target, "session"), session)) {
      count(&XrServerStats::refused_token);
      log::warn("teleop: refused a WebSocket without the paired page's credential (pair with the code on the terminal)");
      reply(http::status::forbidden, "not paired\n", "text/plain");
      return;
    }
    bool expected = false;
    if (!active_.compare_exchange_strong(expected, true)) {
      count(&XrServerStats::refused_second);
      log::warn("teleop: refused a second controller connection (one is active)");
      reply(http::status::conflict, "a controller is already connected\n", "text/plain");
      return;
    }
    const int fd = sock.native_handle();
    struct Release {
      std::atomic<bool>& a;
      Impl& impl;
      ~Release() {
        std::lock_guard<std::mutex> lk(impl.mu);
        impl.controller_fd = -1;
        a = false;
      }
    } release{active_, *impl_};
    {
      std::lock_guard<std::mutex> lk(impl_->mu);
      impl_->controller_fd = fd;
    }
    {  // paired again since the check above: the new pairing's shutdown may have missed this socket
      std::lock_guard<std::mutex> lk(mu_);
      if (session_ != session) return;
    }
    websocket::stream<tcp::socket&> ws(sock);
    // No limit inside Beast: over its limit Beast sends a close frame and then waits for the
    // peer's answer, which a hostile client never sends (holding the one controller slot). The
    // limit is applied below, and an oversized message drops the TCP connection at once.
    ws.read_message_max(0);
    ws.accept(req);
    set_deadline(fd, xr_clock_s() + opt_.idle_timeout_s);  // the first valid message is due by then
    count(&XrServerStats::connections);
    log::info("teleop: controller connected");
    stream_frames(&ws, fd);
  } catch (const std::exception&) {
    // a broken connection ends its handler; the arm sees a stale stream (xr_teleop.h)
  }
}

void XrServer::stream_frames(void* stream, int fd) {
  auto& ws = *static_cast<websocket::stream<tcp::socket&>*>(stream);
  tcp::socket& sock = ws.next_layer();
  double tokens = 1, last = xr_clock_s();
  const double burst = std::max(1.0, opt_.max_rate_hz * 0.05);
  while (!stop_) {
    beast::flat_buffer msg;
    beast::error_code ec;
    bool oversized = false;
    do {
      ws.read_some(msg, opt_.max_message + 1 - std::min(msg.size(), opt_.max_message), ec);
      if (ec) break;
      oversized = msg.size() > opt_.max_message;
    } while (!oversized && !ws.is_message_done());
    if (oversized) {
      count(&XrServerStats::closed_oversized);
      log::warn("teleop: dropped the controller connection: a message over {} bytes", opt_.max_message);
      beast::error_code ignored;
      sock.shutdown(tcp::socket::shutdown_both, ignored);  // closed when the handler ends
      return;
    }
    if (ec) return;  // closed
    const double now = xr_clock_s();
    tokens = std::min(burst, tokens + (now - last) * opt_.max_rate_hz);
    last = now;
    if (tokens < 1) {  // over the rate: not parsed now, but the newest is kept for the reaper
      std::lock_guard<std::mutex> lk(mu_);
      ++stats_.dropped_flood;
      held_text_ = beast::buffers_to_string(msg.data());
      held_s_ = now;
      continue;
    }
    tokens -= 1;
    const std::string text = beast::buffers_to_string(msg.data());
    if (is_keepalive(text)) {  // the page waiting for the operator: the connection is alive
      count(&XrServerStats::keepalives);
      set_deadline(fd, now + opt_.idle_timeout_s);
      continue;
    }
    try {
      XrFrame f = parse_xr_message(text, opt_.max_message);
      set_deadline(fd, now + opt_.idle_timeout_s);
      std::lock_guard<std::mutex> lk(mu_);
      latest_ = std::move(f);
      latest_s_ = now;
      held_text_.clear();  // older than this one
      ++stats_.frames;
    } catch (const Error&) {
      count(&XrServerStats::dropped_malformed);  // does not keep the connection alive
    }
  }
}

std::string XrServer::page_html(int port) {
  // The page: pairs (the code from its URL's fragment, #pair=CODE, or typed by the operator) for a
  // session credential it keeps in sessionStorage (a reload reconnects without pairing again),
  // connects back with it, streams the right controller's grip pose and gamepad each XR frame as
  // dq.xr v1, and shows the connection, the rate and the pause state. No secret is in the page.
  return fmt::format(R"HTML(<!doctype html>
<html><head><meta charset="utf-8"><title>dq teleop</title></head>
<body style="font: 20px sans-serif; margin: 2em">
<h1>dq teleop</h1>
<p id="status">pairing with the robot on port {port}...</p>
<form id="pairing" style="display: none">
  <label>Pairing code (shown on the dq terminal): <input id="code" autocomplete="off" size="12"
    style="font-size: 28px"></label> <button id="pair" style="font-size: 28px">Pair</button>
</form>
<button id="start" style="font-size: 28px">Start VR</button>
<p>Squeeze (grip) pauses the arm; on release your hand's pose is the new reference.</p>
<script>
const status = document.getElementById("status");
const form = document.getElementById("pairing");
let ws = {{readyState: 3, send: () => {{}}}};
let sent = 0, paused = false, t0 = performance.now();
// The code from the pairing URL's fragment, which then leaves the address bar and the history.
const fromUrl = (location.hash.match(/pair=([0-9A-Za-z-]+)/) || [])[1];
if (location.hash) history.replaceState(null, "", location.pathname);
async function pair(code) {{
  const r = await fetch("/pair", {{method: "POST", headers: {{"Content-Type": "application/json"}},
                                  body: JSON.stringify({{code: code}})}});
  const j = await r.json().catch(() => ({{}}));
  if (!r.ok || !j.session) throw new Error(j.error || ("pairing refused (" + r.status + ")"));
  sessionStorage.setItem("dq-session", j.session);
}}
function askCode(why) {{
  status.textContent = why;
  form.style.display = "";
  document.getElementById("code").focus();
}}
form.onsubmit = async (e) => {{
  e.preventDefault();
  try {{
    await pair(document.getElementById("code").value);
    form.style.display = "none";
    connect(0);
  }} catch (err) {{
    askCode(err.message);
  }}
}};
// Connects with the session; a connection refused before it opens is retried (a previous page's
// connection may still be closing), then the session is dropped and the code asked for.
function connect(tries) {{
  const session = sessionStorage.getItem("dq-session");
  if (!session) return askCode("not paired: enter the pairing code the dq terminal shows");
  let opened = false;
  ws = new WebSocket("ws://" + location.host + "/ws?session=" + encodeURIComponent(session));
  ws.onopen = () => {{ opened = true; status.textContent = "connected"; }};
  ws.onclose = () => {{
    if (opened) return status.textContent = "disconnected (reload to reconnect)";
    if (tries < 3) return setTimeout(() => connect(tries + 1), 1000);
    sessionStorage.removeItem("dq-session");
    askCode("refused by the robot (paired elsewhere, or dq restarted): enter the pairing code the dq terminal shows");
  }};
}}
(async () => {{
  if (fromUrl) {{
    try {{
      await pair(fromUrl);
    }} catch (err) {{
      return askCode(err.message);
    }}
  }}
  connect(0);
}})();
setInterval(() => {{
  // A keep-alive while no frames flow (before Start VR, or the controller out of view): the server
  // closes a controller connection silent for longer than its idle timeout.
  if (ws.readyState === 1 && sent === 0) ws.send(JSON.stringify({{v: 1, keepalive: true}}));
  const hz = sent / ((performance.now() - t0) / 1000);
  sent = 0; t0 = performance.now();
  if (ws.readyState === 1) status.textContent = "connected, " + hz.toFixed(0) + " Hz" + (paused ? ", PAUSED" : "");
}}, 1000);
document.getElementById("start").onclick = async () => {{
  const session = await navigator.xr.requestSession("immersive-vr", {{optionalFeatures: ["hand-tracking"]}});
  const gl = document.createElement("canvas").getContext("webgl", {{xrCompatible: true}});
  session.updateRenderState({{baseLayer: new XRWebGLLayer(session, gl)}});
  const space = await session.requestReferenceSpace("local");
  const onFrame = (time, frame) => {{
    session.requestAnimationFrame(onFrame);
    for (const src of session.inputSources) {{
      if (src.handedness !== "right" || !src.gripSpace || ws.readyState !== 1) continue;
      const pose = frame.getPose(src.gripSpace, space);
      if (!pose) continue;
      const o = pose.transform.position, q = pose.transform.orientation, g = src.gamepad;
      const buttons = g ? g.buttons.map(b => ({{pressed: b.pressed, value: b.value}})) : [];
      paused = buttons.length > 1 && buttons[1].pressed;
      // Hand tracking: the 25 joints in XRHand order (left out unless every joint is tracked).
      let hand = undefined;
      if (src.hand) {{
        const joints = [];
        for (const j of src.hand.values()) {{
          const jp = frame.getJointPose(j, space);
          if (!jp) break;
          const p = jp.transform.position;
          joints.push([+p.x.toFixed(5), +p.y.toFixed(5), +p.z.toFixed(5)]);
        }}
        if (joints.length === 25) hand = {{handedness: src.handedness, joints: joints}};
      }}
      ws.send(JSON.stringify({{v: 1, t: time / 1000, pose: [o.x, o.y, o.z, q.x, q.y, q.z, q.w],
                               buttons: buttons, axes: g ? Array.from(g.axes) : [], hand: hand}}));
      sent++;
    }}
  }};
  session.requestAnimationFrame(onFrame);
}};
</script>
</body></html>
)HTML",
                     fmt::arg("port", port));
}

}  // namespace dq::hw
