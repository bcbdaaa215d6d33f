// dq view: a local web page showing a dataset, an evaluation folder or a run folder.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <memory>
#include <thread>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "view/view.h"

namespace dq::cli {
namespace {

std::atomic<bool> g_stop{false};

struct ViewOpts {
  std::string dir;
  int port = 8765;
  std::vector<std::string> hosts;
  double seconds = 0;
};

int run_view(const ViewOpts& o) {
  auto site = std::make_shared<const view::Site>(o.dir);
  view::ServerOptions so;
  so.port = o.port;
  so.hosts = o.hosts;
  view::Server server(site, so);
  std::printf("dq view: %s %s on %s (127.0.0.1 only; Ctrl-C stops)\n", view::kind_name(site->kind()), o.dir.c_str(),
              server.url().c_str());
  std::fflush(stdout);
  g_stop = false;
  auto old_int = std::signal(SIGINT, [](int) { g_stop = true; });
  auto old_term = std::signal(SIGTERM, [](int) { g_stop = true; });
  const auto t0 = std::chrono::steady_clock::now();
  while (!g_stop && (o.seconds <= 0 || std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(o.seconds)))
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  std::signal(SIGINT, old_int);
  std::signal(SIGTERM, old_term);
  const auto st = server.stats();
  std::printf("dq view: stopped after %lld requests (refused: %lld host, %lld origin, %lld method, %lld path)\n",
              static_cast<long long>(st.requests), static_cast<long long>(st.refused_host),
              static_cast<long long>(st.refused_origin), static_cast<long long>(st.refused_method),
              static_cast<long long>(st.refused_path));
  return kExitOk;
}

CommandSpec view_spec() {
  return {"view",
          "Show a dataset, an evaluation or a training run in a local web page",
          "Serves one page on 127.0.0.1:PORT (never other interfaces) and prints its URL; open it in a\n"
          "browser on this machine (from another machine: ssh -L PORT:127.0.0.1:PORT, then\n"
          "http://localhost:PORT/). What it shows depends on the folder:\n"
          "  a dataset (dq collect, dq data ...): the episodes; per episode a frame scrubber over every\n"
          "    camera's colour and depth, plots of the TCP position, the hand joints and the hand code\n"
          "    (derived/hand_code, after dq reindex) with the frame and the phases marked, and the frame's\n"
          "    cloud in 3D as training computes it (all cameras, base frame, workspace box, 5 mm voxels);\n"
          "  an evaluation folder (dq eval --out): the success table, every trial's phases, video and\n"
          "    top-view plot (dq eval --video), failures first;\n"
          "  a run folder (dq train --out, dq export -o): the loss curves, run.json, the configuration,\n"
          "    the checkpoints, and evaluations found next to the run that name it or a checkpoint.\n"
          "The page is compiled into dq and loads nothing from the internet. Requests must name this\n"
          "server (Host localhost or 127.0.0.1, or a --host-name), only GET is answered, and only files\n"
          "inside the folder are served. Serves until Ctrl-C or SIGTERM (or --seconds).",
          {"dq view sample_data/pick_place", "dq view out/demo/shipped", "dq view sample_data/policies/pick_place_dqrise --port 9000"},
          [](CLI::App& app) {
            auto o = std::make_shared<ViewOpts>();
            app.add_option("dir", o->dir, "A dataset, an evaluation folder (dq eval --out) or a run folder (dq train --out)")
                ->required();
            app.add_option("--port", o->port, "TCP port on 127.0.0.1 (0: any free port)")
                ->capture_default_str()
                ->check(CLI::Range(0, 65535));
            app.add_option("--host-name", o->hosts,
                           "A Host name to accept besides localhost and 127.0.0.1 (e.g. this machine's name, for a "
                           "tunnel); repeatable");
            app.add_option("--seconds", o->seconds, "Stop after this long (0: until Ctrl-C)")
                ->capture_default_str()
                ->check(non_negative);
            return [o] { return run_view(*o); };
          }};
}

DQ_REGISTER_COMMAND(view_spec());

}  // namespace
}  // namespace dq::cli
