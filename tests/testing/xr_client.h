// Test helper: a scripted WebXR controller — a WebSocket client of hw::XrServer on 127.0.0.1, as
// the served page is in the headset — a plain HTTP GET of the page, pairing (POST /pair with the
// code the server printed), and a connection made as the paired page makes it (its session
// credential, its origin) to a server a dq command starts. Boost.Beast stays in xr_client.cc.
#pragma once
#include <memory>
#include <string>

#include "tests/testing/testing.h"

namespace dq::testing {

class XrClient {
 public:
  // Connects to ws://127.0.0.1:port<target> sending `origin` (none if empty); throws
  // boost::beast::system_error (a std::runtime_error) on a refused handshake.
  XrClient(int port, const std::string& origin, const std::string& target);
  ~XrClient();
  XrClient(const XrClient&) = delete;
  XrClient& operator=(const XrClient&) = delete;
  void send(const std::string& m);  // one text message

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// GET / from the server: the page (status checked by the caller through `status`).
std::string xr_get_page(int port, int* status = nullptr);

// A TCP port free on 127.0.0.1 now (for a rig file's vr: {port: ...}).
int free_port();

// POST /pair as the page sends it (its Origin unless `origin` is given): the session credential
// the server answers, or "" if it refused (the HTTP status in *status).
std::string xr_pair(int port, const std::string& code, int* status = nullptr, std::string origin = "");

// The controller's WebSocket as the paired page opens it: its Origin, its session credential.
std::unique_ptr<XrClient> connect_paired(int port, const std::string& session);

// The two below read the terminal of the dq command running in this process: they are defined in
// run_dq.cc, compiled into the test binaries that link the dq_cli object library.

// The newest pairing URL (http://localhost:PORT/#pair=CODE) the dq command running in this
// process (run_dq) has printed on its terminal, waiting up to `seconds` for one; "" if none.
std::string pairing_url_on_terminal(int port, double seconds = 20.0);

// Connects to the server of the dq command running in this process as the operator's page
// does: with *session if it holds one (the page reconnecting), else paired first with the code
// its terminal shows (the session then kept in *session). Throws std::runtime_error if no
// pairing URL was printed or pairing was refused.
std::unique_ptr<XrClient> connect_as_page(int port, std::string* session = nullptr, double seconds = 20.0);

}  // namespace dq::testing
