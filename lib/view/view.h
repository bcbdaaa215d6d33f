// dq/view: the local results viewer behind `dq view` — one web page, served on 127.0.0.1 only,
// that shows one folder dq wrote:
//   - a dataset (episodes, EPISODE.md): its episodes; per episode a frame scrubber over every
//     camera's colour and depth (false colour), the TCP position, hand joints and hand code
//     (derived/hand_code, when present) over time with the current frame marked, the phase
//     annotations, and the current frame's cloud in 3D (computed here as training does: every
//     camera's depth back-projected into the base frame, cropped to the workspace box and
//     voxelised, lib/perception; sent as a compact binary array to the page's own WebGL renderer);
//   - an evaluation folder (dq eval --out): the Table-I-style table of results.csv, every trial
//     with its phases, video and top-view plot, failures first;
//   - a run folder (dq train --out, or dq export's folder): the loss curves (loss.csv), the
//     resolved configuration, the checkpoints, and evaluations found for the run or its
//     checkpoints (evaluation folders within two levels of the run's parent whose provenance
//     names the run as a checkpoint input).
// The page (lib/view/page/: index.html, app.js, style.css) is compiled into the program; it loads
// nothing from anywhere but this server (its Content-Security-Policy says so).
//
// The server's rules are those of the teleop server (hw/xr_server.h):
//   - bound to 127.0.0.1 only;
//   - every request's Host must be localhost or 127.0.0.1 (with this port or none) or a name in
//     ServerOptions::hosts, else 403 (a DNS-rebinding page cannot read it); a request with an
//     Origin header must carry this server's own origin, else 403;
//   - only GET (anything else: 405); only the page, its API and files inside the shown folder
//     (a path with "..", a backslash, a NUL or leading to outside the folder, symlinks included:
//     403);
//   - every response carries X-Frame-Options: DENY, Content-Security-Policy with frame-ancestors
//     'none', no-store, nosniff, no-referrer;
//   - at most max_connections at once (more are closed at accept), one request per connection,
//     which must arrive within request_timeout_s and be answered within response_timeout_s
//     (a slow or idle client does not hold a thread).
#pragma once
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace dq::view {

namespace stdfs = std::filesystem;

enum class Kind { dataset, eval, run };
const char* kind_name(Kind k);  // "dataset", "eval", "run"
// What the folder is; throws dq::Error naming it when it is none of the three.
Kind detect_kind(const stdfs::path& dir);

struct Response {
  int status = 200;
  std::string type = "application/json";
  std::string body;
  bool range_ok = false;  // a file: byte ranges may be served (videos)
};

// The content: GET targets -> responses, for one folder (what the server serves; the rules above
// are the server's). Targets:
//   /, /index.html, /app.js, /style.css        the page
//   /api/summary                               {kind, name, path}
//   dataset: /api/episodes, /api/episode/I, /api/cloud/I/F (binary, below),
//            /img/I/CAM/F/color.png, /img/I/CAM/F/depth.png (false colour)
//   eval:    /api/eval;  run: /api/run;  both: /file/REL (a file inside the folder)
// The cloud: little-endian uint32 n, then n x 3 float32 xyz (m, base frame), then n x 3 uint8 rgb.
class Site {
 public:
  explicit Site(const stdfs::path& dir);  // throws dq::Error naming the folder
  ~Site();
  Kind kind() const { return kind_; }
  const stdfs::path& dir() const { return dir_; }
  Response get(const std::string& target) const;

 private:
  struct Impl;
  stdfs::path dir_;
  Kind kind_;
  std::unique_ptr<Impl> impl_;
};

struct ServerOptions {
  int port = 0;                    // 0: any free port
  std::vector<std::string> hosts;  // Host names accepted besides localhost and 127.0.0.1
  int max_connections = 16;
  double request_timeout_s = 5;    // from accept to a complete request
  double response_timeout_s = 60;  // to write the answer (a video)
};

struct ServerStats {
  int64_t requests = 0;
  int64_t refused_host = 0, refused_origin = 0, refused_method = 0, refused_path = 0, refused_busy = 0;
  int64_t not_found = 0, timed_out = 0;
};

class Server {
 public:
  Server(std::shared_ptr<const Site> site, const ServerOptions& opt = {});  // binds; throws dq::Error
  ~Server();  // stops, closes every connection
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;
  int port() const { return port_; }
  std::string url() const;  // http://127.0.0.1:PORT/
  ServerStats stats() const;
  // The rules, for the tests: is this Host / Origin header value this server's?
  bool host_ok(const std::string& host) const;
  bool origin_ok(const std::string& origin) const;

 private:
  struct Impl;
  void serve();
  void reap();
  void handle(void* socket, int fd);
  ServerOptions opt_;
  std::shared_ptr<const Site> site_;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  mutable std::mutex mu_;
  ServerStats stats_;
  std::thread thread_, reaper_;
};

}  // namespace dq::view
