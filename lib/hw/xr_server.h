// dq/hw: the WebXR teleoperation server — a small web page and a WebSocket on 127.0.0.1 that the
// operator's Quest Browser connects to (`adb reverse tcp:PORT tcp:PORT`, then open the pairing URL
// the server prints, http://localhost:PORT/#pair=CODE; WebXR is allowed on localhost without
// TLS). The page sends, each XR frame,
// the controller's grip pose and buttons as a dq.xr v1 message (hw/xr_teleop.h); the server keeps
// the latest valid frame for the control loop (latest()).
//
// Nobody else drives the arm. A WebSocket on localhost is reachable from any page open in a
// browser on the machine (WebSockets are not bound by the same-origin rule), so:
//   - the server binds to 127.0.0.1 only;
//   - pairing: the page anyone on the machine can fetch (GET /) carries no secret. The server
//     prints on the terminal a one-time pairing URL, http://localhost:PORT/#pair=CODE, and the
//     code alone (10 characters of Crockford base32, ~50 bits; shown as XXXXX-XXXXX), for the
//     operator to open or type on the headset. The page exchanges the code once (POST /pair,
//     {"code": "..."}, with the page's Origin) for a random 128-bit session credential; the code
//     is compared in constant time, is single-use (a new one is printed after each pairing, for
//     pairing again, which replaces the paired page and closes its connection), expires after
//     pair_ttl_s (an attempt after that is refused and a new code printed), and after
//     max_pair_failures wrong codes it is replaced by a new one and pairing refuses everything
//     for pair_lockout_s (HTTP 429);
//   - an upgrade must carry the Origin of the server's own page (http://localhost:PORT or
//     http://127.0.0.1:PORT) and the paired page's session credential
//     (ws://localhost:PORT/ws?session=...); otherwise it is refused (HTTP 403) and logged;
//   - every request's Host header must name this server: localhost or 127.0.0.1 (with this port or
//     none) or a name the rig lists (vr: {hosts: [...]}); otherwise 403 — a DNS-rebinding page,
//     whose Host is its own name, cannot read the page or open the socket;
//   - every response carries X-Frame-Options: DENY and Content-Security-Policy: frame-ancestors
//     'none' (no other site can frame the page), no-store and nosniff;
//   - a refused Origin or Host is logged truncated to 80 printable characters;
//   - while one controller is connected, a second connection is refused (HTTP 409), not merged;
//   - a connection must complete its HTTP request (or upgrade) within handshake_timeout_s, and the
//     controller's connection must deliver a valid message (a frame, or the keep-alive the page
//     sends while it waits for the operator: {"v": 1, "keepalive": true}) at least every
//     idle_timeout_s; otherwise it is closed (a malformed or flooding message does not count), so
//     neither a slow client nor an idle one holds a thread or the controller slot;
//   - at most max_connections connections at once (more are closed at accept); when the process
//     runs out of file descriptors the accept loop backs off (100 ms) instead of spinning; a
//     connection whose thread cannot be created is closed and counted, never an abort;
//   - a message larger than max_message bytes closes that connection; malformed messages are
//     dropped; messages beyond max_rate_hz are dropped (a flood cannot starve the loop or move the
//     arm faster than frames arrive from a real page) — except the newest of a burst, which is kept
//     and taken within 20 ms once the rate allows (stats().frames_late), so the stream's last state
//     (a trigger released at the end of a burst) is never lost.
// Every refusal and drop is counted in stats(). Threads: one for the server; latest() and
// stats() are safe from any thread.
#pragma once
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "hw/xr_teleop.h"

namespace dq::hw {

struct XrServerOptions {
  int port = 0;                 // 0: any free port
  size_t max_message = 4096;    // bytes
  double max_rate_hz = 200;     // messages per second kept; the rest dropped
  std::vector<std::string> hosts;   // Host names accepted besides localhost and 127.0.0.1 (rig vr.hosts)
  double handshake_timeout_s = 5;   // from accept to a complete request / upgrade
  double idle_timeout_s = 5;        // the controller's connection: longest gap between valid messages
  int max_connections = 16;         // at once (page fetches, upgrades, the controller)
  double pair_ttl_s = 300;          // a pairing code's life
  int max_pair_failures = 5;        // wrong codes before the code is replaced
  double pair_lockout_s = 2;        // after that, every pairing attempt refused for this long
};

struct XrServerStats {
  int64_t pages = 0, connections = 0, frames = 0;
  int64_t refused_origin = 0, refused_second = 0, refused_host = 0, refused_busy = 0;
  int64_t refused_token = 0;     // WebSocket upgrades without the paired page's session credential
  int64_t pairings = 0;          // codes exchanged for a session
  int64_t refused_pairing = 0;   // wrong, expired or locked-out pairing attempts
  int64_t pair_codes = 0;        // pairing codes issued (the first, after each pairing, expiry or lockout)
  int64_t dropped_malformed = 0, dropped_flood = 0, closed_oversized = 0;
  int64_t timed_out = 0;       // connections closed by the handshake or idle timeout
  int64_t accept_backoffs = 0; // accept failures (out of descriptors) waited out
  int64_t thread_failures = 0; // connections closed because no thread could be made for them
  int64_t keepalives = 0;
  int64_t frames_late = 0;     // a burst's newest message beyond the rate, taken when the rate allowed
};

// The clock latest() stamps frames with (steady clock, seconds): XrTeleop's `now` must be on it too.
double xr_clock_s();

class XrServer {
 public:
  explicit XrServer(const XrServerOptions& opt = {});  // binds and starts serving; throws dq::Error
  ~XrServer();                                          // stops, closes every connection
  XrServer(const XrServer&) = delete;
  XrServer& operator=(const XrServer&) = delete;

  int port() const { return port_; }
  std::string url() const;  // http://localhost:PORT/ (the page; it asks for the pairing code)
  // The current one-time pairing code (as printed, XXXXX-XXXXX) and http://localhost:PORT/#pair=CODE.
  std::string pairing_code() const;
  std::string pairing_url() const;
  bool paired() const;  // a page holds a session credential
  // The latest valid frame and the time (s, xr_clock_s()) it arrived; false before the first.
  bool latest(XrFrame* f, double* received_s) const;
  bool connected() const { return active_.load(); }
  XrServerStats stats() const;

  // The page the server serves (no secret in it: it pairs with the code in its URL's fragment or
  // typed by the operator): documented, and tested for its contents.
  static std::string page_html(int port);

 private:
  struct Impl;
  void serve();
  void reap();
  void handle(void* socket);
  // handle()'s controller part: reads its WebSocket (`stream`, on socket fd) until it closes or
  // the server stops, rate-limited, keeping the newest valid frame.
  void stream_frames(void* stream, int fd);
  void count(int64_t XrServerStats::*field);  // one more of a stats_ counter (under mu_)
  void set_deadline(int fd, double t);
  bool host_ok(const std::string& host) const;
  bool origin_ok(const std::string& origin) const;
  // POST /pair: the code in `body` exchanged for a session; the HTTP status and the JSON answer.
  int pair(const std::string& body, std::string* answer);
  std::string issue_code_locked(double now);  // a new code (mu_ held); returns the line to print
  void announce(const std::string& line) const;
  XrServerOptions opt_;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
  // Pairing (under mu_): the current code (normalised, no dash), when it expires, the wrong tries
  // against it, the end of a lockout, and the paired page's session credential (empty: none).
  std::string code_, session_;
  double code_expires_ = 0, locked_until_ = 0;
  int code_failures_ = 0;
  std::atomic<bool> stop_{false}, active_{false};
  mutable std::mutex mu_;
  XrFrame latest_;
  double latest_s_ = -1;
  std::string held_text_;  // the newest message dropped by the rate limit (empty: none)
  double held_s_ = -1;
  XrServerStats stats_;
  std::thread thread_, reaper_;
};

}  // namespace dq::hw
