// The WebXR teleop server (hw/xr_server.h) against a scripted client on this machine: the page
// carries no secret; only a client that paired with the one-time code the server prints (single
// use, constant-time compared, bounded wrong tries, expiring) gets the session credential that
// opens the controller stream; a connection with the page's origin and that credential streams
// frames; a wrong origin, no credential, a second controller, malformed, oversized and flooding
// messages are refused or dropped and counted, and the latest frame (what would move the arm) is
// unaffected.
#include "hw/xr_server.h"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <thread>
#include <vector>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/error.hpp>
#include <fmt/format.h>

#include "tests/testing/xr_client.h"

namespace dq::hw {
namespace {

namespace beast = boost::beast;
using Client = testing::XrClient;
using testing::wait_for;

std::string msg(double x, bool pause = false) {
  return fmt::format(R"({{"v": 1, "t": 0, "pose": [{}, 1.2, -0.3, 0, 0, 0, 1], "buttons": [{{"pressed": false, "value": 0}}, {{"pressed": {}, "value": 0}}]}})",
                     x, pause ? "true" : "false");
}

std::string get_page(int port) {
  int status = 0;
  std::string page = testing::xr_get_page(port, &status);
  EXPECT_EQ(status, 200);
  return page;
}

// Pairs as the operator's page does (the code the server printed): the session credential.
std::string pair(const XrServer& server) {
  int status = 0;
  const std::string session = testing::xr_pair(server.port(), server.pairing_code(), &status);
  EXPECT_EQ(status, 200);
  EXPECT_EQ(session.size(), 32u);
  return session;
}

// Every run of 32 hex digits in `text` (what a token or credential looks like).
std::vector<std::string> hex_runs(const std::string& text) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i < text.size()) {
    size_t j = i;
    while (j < text.size() && std::isxdigit(static_cast<unsigned char>(text[j]))) ++j;
    if (j - i >= 32) out.push_back(text.substr(i, 32));
    i = j + 1;
  }
  return out;
}

// A local process (any app, any script on the machine) fetches the page and uses whatever
// secret-looking string it carries, as the old token or as a session credential: it never gets
// the controller slot, so it can never hold the dead-man.
TEST(XrServer, FetchingThePageGivesNothingThatTakesTheSlot) {
  XrServer server;
  const int port = server.port();
  const std::string page = get_page(port);
  EXPECT_NE(page.find("immersive-vr"), std::string::npos);
  std::vector<std::string> found = hex_runs(page);
  const std::string quoted = "const token = \"";  // where the page used to carry it
  if (page.find(quoted) != std::string::npos) found.push_back(page.substr(page.find(quoted) + quoted.size(), 32));
  const std::string origin = fmt::format("http://localhost:{}", port);
  for (const auto& t : found) {
    for (const std::string target : {"/ws?token=" + t, "/ws?session=" + t}) {
      try {
        Client c(port, origin, target);
        EXPECT_FALSE(wait_for([&] { return server.connected(); }, 0.2))
            << "the page's '" << t << "' opened the controller slot (" << target << ")";
      } catch (const beast::system_error&) {  // refused: what must happen
      }
    }
  }
  EXPECT_EQ(server.stats().connections, 0);
  EXPECT_EQ(server.stats().frames, 0);
}

TEST(XrServer, ThePageCarriesNoSecretAndAPairedPageStreamsFrames) {
  XrServer server;
  ASSERT_GT(server.port(), 0);
  const std::string page = get_page(server.port());
  const std::string code = server.pairing_code();
  EXPECT_EQ(code.size(), 11u);  // XXXXX-XXXXX
  EXPECT_EQ(page.find(code), std::string::npos);
  EXPECT_EQ(page.find(code.substr(0, 5) + code.substr(6)), std::string::npos);
  EXPECT_NE(page.find("\"/pair\""), std::string::npos);
  EXPECT_NE(page.find("pair="), std::string::npos);  // it reads the code from its URL's fragment
  EXPECT_NE(page.find("immersive-vr"), std::string::npos);
  EXPECT_EQ(server.pairing_url(), fmt::format("http://localhost:{}/#pair={}", server.port(), code));
  EXPECT_FALSE(server.paired());
  const std::string session = pair(server);
  EXPECT_TRUE(server.paired());
  EXPECT_EQ(get_page(server.port()).find(session), std::string::npos);  // nor once paired
  const std::string origin = fmt::format("http://localhost:{}", server.port());
  Client c(server.port(), origin, "/ws?session=" + session);
  EXPECT_TRUE(wait_for([&] { return server.connected(); }));
  c.send(msg(0.25));
  XrFrame f;
  double at = 0;
  ASSERT_TRUE(wait_for([&] { return server.latest(&f, &at); }));
  EXPECT_DOUBLE_EQ(f.p.x(), 0.25);
  EXPECT_EQ(server.stats().frames, 1);
  EXPECT_EQ(server.stats().pairings, 1);
}

// Pairing: without it no client takes the slot; the code works once; a new pairing replaces the
// paired page (its connection closed, its credential refused); wrong codes are bounded (after
// max_pair_failures the code is replaced and pairing locked out for a while); codes expire; a
// pairing attempt from another site's page does not count; the code may be typed loosely.
TEST(XrServer, PairingIsRequiredSingleUseAndBounded) {
  XrServerOptions o;
  o.max_pair_failures = 3;
  o.pair_lockout_s = 0.5;
  XrServer server(o);
  const int port = server.port();
  const std::string origin = fmt::format("http://localhost:{}", port);
  // Unpaired: no credential opens the slot.
  EXPECT_THROW(Client(port, origin, "/ws"), beast::system_error);
  EXPECT_THROW(Client(port, origin, "/ws?session="), beast::system_error);
  EXPECT_THROW(Client(port, origin, "/ws?session=0123456789abcdef0123456789abcdef"), beast::system_error);
  EXPECT_FALSE(server.connected());
  EXPECT_EQ(server.stats().refused_token, 3);
  // Another site's page cannot spend the attempts.
  int status = 0;
  EXPECT_EQ(testing::xr_pair(port, "00000-00000", &status, "https://evil.example"), "");
  EXPECT_EQ(status, 403);
  EXPECT_EQ(server.stats().refused_pairing, 0);
  // The code, typed in lower case without its dash, pairs; used again, it is refused.
  const std::string code = server.pairing_code();
  std::string typed = code.substr(0, 5) + code.substr(6);
  for (char& ch : typed) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  const std::string first = testing::xr_pair(port, typed, &status);
  ASSERT_EQ(status, 200);
  EXPECT_EQ(testing::xr_pair(port, code, &status), "");
  EXPECT_EQ(status, 403);
  EXPECT_NE(server.pairing_code(), code);  // a new one for pairing again
  auto c = std::make_unique<Client>(port, origin, "/ws?session=" + first);
  ASSERT_TRUE(wait_for([&] { return server.connected(); }));
  // Pairing again replaces the first page: its connection closes, its credential is refused.
  const std::string second = pair(server);
  EXPECT_NE(second, first);
  EXPECT_TRUE(wait_for([&] { return !server.connected(); }));
  c.reset();
  EXPECT_THROW(Client(port, origin, "/ws?session=" + first), beast::system_error);
  Client ok(port, origin, "/ws?session=" + second);
  EXPECT_TRUE(wait_for([&] { return server.connected(); }));
  // Wrong codes: three refused, then the code is replaced and every attempt refused (429) for
  // the lockout, even the code that was right; after it the new code pairs.
  const std::string before = server.pairing_code();
  const int64_t codes = server.stats().pair_codes;
  for (const char* wrong : {"00000-00000", "ZZZZZ-ZZZZZ", "12345-6789A"}) {
    EXPECT_EQ(testing::xr_pair(port, wrong, &status), "");
    EXPECT_EQ(status, 403);
  }
  EXPECT_EQ(server.stats().pair_codes, codes + 1);
  const std::string after = server.pairing_code();
  EXPECT_NE(after, before);
  EXPECT_EQ(testing::xr_pair(port, before, &status), "");
  EXPECT_EQ(status, 429);
  EXPECT_EQ(testing::xr_pair(port, after, &status), "");
  EXPECT_EQ(status, 429);
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  EXPECT_EQ(testing::xr_pair(port, before, &status), "");
  EXPECT_EQ(status, 403);
  EXPECT_EQ(testing::xr_pair(port, after, &status).size(), 32u);
  EXPECT_EQ(status, 200);
  EXPECT_EQ(server.stats().refused_pairing, 7);
  EXPECT_EQ(server.stats().pairings, 3);
}

TEST(XrServer, APairingCodeExpires) {
  XrServerOptions o;
  o.pair_ttl_s = 0.3;
  XrServer server(o);
  const std::string code = server.pairing_code();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  int status = 0;
  EXPECT_EQ(testing::xr_pair(server.port(), code, &status), "");
  EXPECT_EQ(status, 403);
  EXPECT_FALSE(server.paired());
  EXPECT_NE(server.pairing_code(), code);  // a new one, printed
  EXPECT_EQ(testing::xr_pair(server.port(), server.pairing_code(), &status).size(), 32u);
  EXPECT_EQ(status, 200);
}

TEST(XrServer, StrangersAreRefusedAndTheArmIsUnaffected) {
  XrServer server;
  const int port = server.port();
  const std::string session = pair(server);
  const std::string origin = fmt::format("http://localhost:{}", port), good = "/ws?session=" + session;
  // A page elsewhere (any site open in the browser), no origin at all, a wrong or missing credential.
  EXPECT_THROW(Client(port, "https://evil.example", good), beast::system_error);
  EXPECT_THROW(Client(port, "", good), beast::system_error);
  EXPECT_THROW(Client(port, origin, "/ws?session=0123456789abcdef0123456789abcdef"), beast::system_error);
  EXPECT_THROW(Client(port, origin, "/ws"), beast::system_error);
  auto st = server.stats();
  EXPECT_EQ(st.refused_origin, 2);
  EXPECT_EQ(st.refused_token, 2);
  // The controller connects; a second one is refused, not merged.
  Client c(port, origin, good);
  ASSERT_TRUE(wait_for([&] { return server.connected(); }));
  EXPECT_THROW(Client(port, origin, good), beast::system_error);
  EXPECT_EQ(server.stats().refused_second, 1);
  c.send(msg(0.1));
  ASSERT_TRUE(wait_for([&] { return server.stats().frames == 1; }));
  // Malformed messages are dropped; the latest frame stays the good one.
  c.send("{not json");
  c.send(R"({"v": 1, "pose": [0, 0, 0, 0, 0, 0, 5]})");
  ASSERT_TRUE(wait_for([&] { return server.stats().dropped_malformed == 2; }));
  XrFrame f;
  ASSERT_TRUE(server.latest(&f, nullptr));
  EXPECT_DOUBLE_EQ(f.p.x(), 0.1);
  // A flood: 2000 messages as fast as the socket takes them; at most the rate limit's worth kept.
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 2000; ++i) c.send(msg(0.2));
  ASSERT_TRUE(wait_for([&] { return server.stats().frames + server.stats().dropped_flood >= 2001; }, 5.0));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  st = server.stats();
  EXPECT_GT(st.dropped_flood, 0);
  EXPECT_LE(st.frames - 1, 200 * secs + 11) << secs << " s";
  // An oversized message closes the connection; the frame kept is not from it.
  try {
    c.send(std::string(5000, ' '));
  } catch (const std::exception&) {
  }
  EXPECT_TRUE(wait_for([&] { return server.stats().closed_oversized == 1; }));
  EXPECT_TRUE(wait_for([&] { return !server.connected(); }));
  ASSERT_TRUE(server.latest(&f, nullptr));
  EXPECT_DOUBLE_EQ(f.p.x(), 0.2);
  // The controller can connect again after its connection closed.
  Client again(port, origin, good);
  EXPECT_TRUE(wait_for([&] { return server.connected(); }));
}

// A burst beyond the rate limit (a page catching up after a stall) that ends with the trigger
// released: the burst's last message is the one the arm ends up with, not one of its first.
TEST(XrServer, TheRateLimitKeepsTheNewestFrameOfABurst) {
  XrServer server;
  const std::string origin = fmt::format("http://localhost:{}", server.port());
  Client c(server.port(), origin, "/ws?session=" + pair(server));
  ASSERT_TRUE(wait_for([&] { return server.connected(); }));
  for (int i = 0; i < 300; ++i) c.send(msg(0.3, /*pause=*/true));
  c.send(msg(0.9, /*pause=*/false));
  XrFrame f;
  EXPECT_TRUE(wait_for([&] { return server.latest(&f, nullptr) && f.p.x() == 0.9; }, 2.0)) << "latest x " << f.p.x();
  EXPECT_FALSE(f.button(1));
  EXPECT_GT(server.stats().dropped_flood, 0);
  EXPECT_GE(server.stats().frames_late, 1);
}

// A raw HTTP exchange: `request` sent as is; the response's status line and headers (up to the
// blank line), or "closed" when the server closed the connection without answering.
std::string raw_http(int port, const std::string& request) {
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket s(io);
  s.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  boost::asio::write(s, boost::asio::buffer(request));
  std::string got;
  char buf[4096];
  boost::system::error_code ec;
  while (got.find("\r\n\r\n") == std::string::npos) {
    const size_t n = s.read_some(boost::asio::buffer(buf), ec);
    if (ec) break;
    got.append(buf, n);
  }
  return got.empty() ? "closed" : got.substr(0, got.find("\r\n\r\n"));
}
std::string get_with_host(int port, const std::string& host) {
  return raw_http(port, "GET / HTTP/1.1\r\nHost: " + host + "\r\nConnection: close\r\n\r\n");
}

// DNS rebinding: a page on evil.example resolved to 127.0.0.1 reaches the server with its own
// name as the Host — refused, for the page and for the WebSocket; localhost, 127.0.0.1 (this port
// or none) and the names the rig lists are served. Every answer forbids framing.
TEST(XrServer, TheHostHeaderIsCheckedAndThePageCannotBeFramed) {
  XrServerOptions o;
  o.hosts = {"rig-pc.local"};
  XrServer server(o);
  const int port = server.port();
  for (const std::string host : {fmt::format("evil.example:{}", port), std::string("evil.example"),
                                 fmt::format("localhost:{}", port + 1), std::string(""), fmt::format("127.0.0.1.evil:{}", port)})
    EXPECT_NE(get_with_host(port, host).find("403"), std::string::npos) << "Host '" << host << "'";
  const std::string upgrade = fmt::format(
      "GET /ws?session={} HTTP/1.1\r\nHost: evil.example:{}\r\nOrigin: http://localhost:{}\r\nUpgrade: websocket\r\n"
      "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n",
      pair(server), port, port);
  EXPECT_NE(raw_http(port, upgrade).find("403"), std::string::npos);
  EXPECT_EQ(server.stats().refused_host, 6);
  EXPECT_FALSE(server.connected());
  for (const std::string host : {fmt::format("localhost:{}", port), fmt::format("LOCALHOST:{}", port),
                                 fmt::format("127.0.0.1:{}", port), std::string("rig-pc.local")}) {
    const std::string head = get_with_host(port, host);
    EXPECT_NE(head.find("200 OK"), std::string::npos) << "Host '" << host << "': " << head;
    EXPECT_NE(head.find("X-Frame-Options: DENY"), std::string::npos) << head;
    EXPECT_NE(head.find("Content-Security-Policy: frame-ancestors 'none'"), std::string::npos) << head;
  }
  EXPECT_NE(get_with_host(port, "nowhere:1").find("X-Frame-Options: DENY"), std::string::npos);  // refusals too
  EXPECT_EQ(server.stats().pages, 4);
}

// A refused Origin of 7,000 characters is logged in one short line.
TEST(XrServer, ARefusedOriginIsLoggedTruncated) {
  XrServer server;
  const int port = server.port();
  const std::string session = pair(server);
  char tmpl[] = "/tmp/dq-xr-log-XXXXXX";
  const int log_fd = mkstemp(tmpl);
  ASSERT_GE(log_fd, 0);
  std::fflush(stderr);
  const int saved = dup(STDERR_FILENO);
  dup2(log_fd, STDERR_FILENO);
  EXPECT_THROW(Client(port, "http://" + std::string(7000, 'a') + ".example", "/ws?session=" + session),
               beast::system_error);
  std::fflush(stderr);
  dup2(saved, STDERR_FILENO);
  close(saved);
  std::string logged(8192 * 2, '\0');
  logged.resize(static_cast<size_t>(pread(log_fd, logged.data(), logged.size(), 0)));
  close(log_fd);
  unlink(tmpl);
  EXPECT_NE(logged.find("refused a WebSocket from origin"), std::string::npos) << logged;
  EXPECT_LT(logged.size(), 400u) << logged.size() << " bytes logged";
  EXPECT_NE(logged.find("bytes)"), std::string::npos) << logged;
}

// A client that connects and sends nothing (or half a request) is closed after the handshake
// timeout; a controller that goes quiet (no valid message: a malformed one does not count) loses
// the slot after the idle timeout, so another can connect; the page's keep-alive keeps it.
TEST(XrServer, HandshakeAndIdleTimeoutsFreeTheThreadAndTheSlot) {
  XrServerOptions o;
  o.handshake_timeout_s = 0.3;
  o.idle_timeout_s = 0.4;
  XrServer server(o);
  const int port = server.port();
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(raw_http(port, "GET / HTTP/1.1\r\nHost: local"), "closed");  // half a request, never finished
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GE(waited, 0.25);
  EXPECT_LT(waited, 2.0);
  EXPECT_TRUE(wait_for([&] { return server.stats().timed_out == 1; }));
  const std::string origin = fmt::format("http://localhost:{}", port), good = "/ws?session=" + pair(server);
  {
    Client c(port, origin, good);
    ASSERT_TRUE(wait_for([&] { return server.connected(); }));
    for (int i = 0; i < 10; ++i) {  // 1 s of keep-alives: still connected
      c.send(R"({"v": 1, "keepalive": true})");
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    EXPECT_TRUE(server.connected());
    EXPECT_GE(server.stats().keepalives, 9);
    c.send(msg(0.1));
    for (int i = 0; i < 10; ++i) {  // then only malformed messages: dropped after 0.4 s
      try {
        c.send("{not json");
      } catch (const std::exception&) {
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    EXPECT_TRUE(wait_for([&] { return !server.connected(); }, 2.0));
  }
  Client idle(port, origin, good);  // connects, never sends
  ASSERT_TRUE(wait_for([&] { return server.connected(); }));
  EXPECT_TRUE(wait_for([&] { return !server.connected(); }, 2.0));
  Client next(port, origin, good);  // the slot is free again
  EXPECT_TRUE(wait_for([&] { return server.connected(); }));
  EXPECT_GE(server.stats().timed_out, 3);
}

// More than max_connections at once: the extra ones are closed at accept (no thread for them);
// once the idle ones time out the server serves again.
TEST(XrServer, ConcurrentConnectionsAreCapped) {
  XrServerOptions o;
  o.max_connections = 3;
  o.handshake_timeout_s = 0.5;
  XrServer server(o);
  const int port = server.port();
  boost::asio::io_context io;
  std::vector<std::unique_ptr<boost::asio::ip::tcp::socket>> held;
  for (int i = 0; i < 3; ++i) {
    held.push_back(std::make_unique<boost::asio::ip::tcp::socket>(io));
    held.back()->connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // the three accepted
  EXPECT_EQ(get_with_host(port, "localhost"), "closed");
  EXPECT_GE(server.stats().refused_busy, 1);
  EXPECT_TRUE(wait_for([&] { return get_with_host(port, "localhost").find("200 OK") != std::string::npos; }, 3.0));
  // The three idle ones time out at about the same moment, not at once: served again means one
  // slot is free, the other two may take a few milliseconds more.
  EXPECT_TRUE(wait_for([&] { return server.stats().timed_out >= 3; }, 2.0)) << server.stats().timed_out;
}

// Out of file descriptors (EMFILE) with a connection waiting: the accept loop backs off instead of
// spinning (it spun at ~93% of a core), and serves again once descriptors are free.
TEST(XrServer, OutOfDescriptorsTheAcceptLoopBacksOff) {
  XrServer server;
  const int port = server.port();
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket waiting(io);
  waiting.open(boost::asio::ip::tcp::v4());  // its descriptor, before the limit
  rlimit saved{};
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &saved), 0);
  rlimit low = saved;
  low.rlim_cur = 256;
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &low), 0);
  std::vector<int> fill;  // every free descriptor below the limit taken
  for (int fd; (fd = open("/dev/null", O_RDONLY)) >= 0;) fill.push_back(fd);
  waiting.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  rusage r0{}, r1{};
  getrusage(RUSAGE_SELF, &r0);
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  getrusage(RUSAGE_SELF, &r1);
  const auto secs = [](const rusage& r) {
    return r.ru_utime.tv_sec + r.ru_stime.tv_sec + 1e-6 * static_cast<double>(r.ru_utime.tv_usec + r.ru_stime.tv_usec);
  };
  const double cpu = secs(r1) - secs(r0);
  const int64_t backoffs = server.stats().accept_backoffs;
  for (int fd : fill) close(fd);
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &saved), 0);
  EXPECT_GE(backoffs, 2);
  EXPECT_LE(backoffs, 10);  // one per 100 ms, not thousands
  EXPECT_LT(cpu, 0.15) << cpu << " s of CPU in 0.6 s";
  EXPECT_TRUE(wait_for([&] { return get_with_host(port, "localhost").find("200 OK") != std::string::npos; }, 3.0));
}

}  // namespace
}  // namespace dq::hw
