// The WebXR teleop server (hw/xr_server.h) against a scripted client on this machine: the page
// carries the token; a connection with the page's origin and token streams frames; a wrong
// origin, a missing token, a second controller, malformed, oversized and flooding messages are
// refused or dropped and counted, and the latest frame (what would move the arm) is unaffected.
#include "hw/xr_server.h"

#include <gtest/gtest.h>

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

TEST(XrServer, ThePageCarriesTheTokenAndItsOriginStreamsFrames) {
  XrServer server;
  ASSERT_GT(server.port(), 0);
  EXPECT_EQ(server.token().size(), 32u);
  const std::string page = get_page(server.port());
  EXPECT_NE(page.find(server.token()), std::string::npos);
  EXPECT_NE(page.find("/ws?token="), std::string::npos);
  EXPECT_NE(page.find("immersive-vr"), std::string::npos);
  const std::string origin = fmt::format("http://localhost:{}", server.port());
  Client c(server.port(), origin, "/ws?token=" + server.token());
  EXPECT_TRUE(wait_for([&] { return server.connected(); }));
  c.send(msg(0.25));
  XrFrame f;
  double at = 0;
  ASSERT_TRUE(wait_for([&] { return server.latest(&f, &at); }));
  EXPECT_DOUBLE_EQ(f.p.x(), 0.25);
  EXPECT_EQ(server.stats().frames, 1);
}

TEST(XrServer, StrangersAreRefusedAndTheArmIsUnaffected) {
  XrServer server;
  const int port = server.port();
  const std::string origin = fmt::format("http://localhost:{}", port), good = "/ws?token=" + server.token();
  // A page elsewhere (any site open in the browser), no origin at all, a wrong or missing token.
  EXPECT_THROW(Client(port, "https://evil.example", good), beast::system_error);
  EXPECT_THROW(Client(port, "", good), beast::system_error);
  EXPECT_THROW(Client(port, origin, "/ws?token=0123456789abcdef0123456789abcdef"), beast::system_error);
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

}  // namespace
}  // namespace dq::hw
