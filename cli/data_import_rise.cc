// dq data import-rise: import a dataset in the public RISE real-world layout.
#include <cstdio>
#include <memory>

#include "cli/command.h"
#include "core/error.h"
#include "core/log.h"
#include "data_formats/import_rise.h"

namespace dq::cli {
namespace {

struct Opts {
  std::string root, out;
  episode::RiseImportOptions o;
  std::vector<std::string> intrinsics, depth_scales;
};

int run_import(Opts& a) {
  for (const auto& s : a.intrinsics) {
    auto eq = s.find('=');
    std::array<double, 4> k{};
    if (eq == std::string::npos ||
        std::sscanf(s.c_str() + eq + 1, "%lf,%lf,%lf,%lf", &k[0], &k[1], &k[2], &k[3]) != 4)
      throw UsageError("--intrinsics takes SERIAL=fx,fy,cx,cy (got '" + s + "')");
    a.o.intrinsics[s.substr(0, eq)] = k;
  }
  for (const auto& s : a.depth_scales) {
    auto eq = s.find('=');
    double v = 0;
    if (eq == std::string::npos || std::sscanf(s.c_str() + eq + 1, "%lf", &v) != 1 || !(v > 0))
      throw UsageError("--depth-scale takes SERIAL=metres_per_unit (got '" + s + "')");
    a.o.depth_scale[s.substr(0, eq)] = v;
  }
  auto r = episode::import_rise(a.root, a.out, a.o);
  log::info("imported {} episodes, {} frames into {}", r.episodes, r.frames, a.out);
  if (r.unmatched_images) log::warn("{} camera frames had no partner within {} ms and were left out", r.unmatched_images,
                                    a.o.sync_tolerance_ms);
  return 0;
}

CommandSpec spec() {
  return {"data import-rise",
          "Import a dataset in the public RISE real-world layout",
          "Reads <root>/[train|val|all/]<demo>/ (metadata.json, timestamp.txt, cam_<serial>/color|depth,\n"
          "tcp/, gripper_command/) and <root>/calib/<timestamp>/ (extrinsics.npy, tcp.npy, optional\n"
          "intrinsics.npy). The pickled .npy files are read by dq's own restricted reader: nothing in\n"
          "them is executed, and a pickle naming anything but numpy arrays and plain data is refused.\n"
          "Extrinsics become each camera's base_T_cam via the in-hand camera's calibration, as RISE's\n"
          "projector computes it. RISE keeps intrinsics in code: give them with --intrinsics unless the\n"
          "calibration folder has intrinsics.npy. Frames end at metadata finish_time; the action of a\n"
          "frame is the next frame's TCP pose; gripper width goes to derived/gripper_width.npy.",
          {"dq data import-rise rise_data/ -o dataset/ --task collect_cups "
           "--intrinsics 750612070851=922.37,922.46,637.55,368.38"},
          [](CLI::App& app) {
            auto a = std::make_shared<Opts>();
            app.add_option("root", a->root, "RISE dataset root (holds calib/ and the demo folders)")->required();
            app.add_option("-o,--out", a->out, "New dq dataset directory")->required();
            app.add_option("--task", a->o.task, "Task name for the episodes")->capture_default_str();
            app.add_option("--split", a->o.split, "Only this sub-folder: train, val or all (default: all present)");
            app.add_option("--inhand-serial", a->o.inhand_serial, "Serial of the in-hand calibration camera")
                ->capture_default_str();
            app.add_option("--intrinsics", a->intrinsics, "SERIAL=fx,fy,cx,cy (repeatable)");
            app.add_option("--depth-scale", a->depth_scales, "SERIAL=metres per depth unit (default 0.001)");
            app.add_option("--sync-tolerance-ms", a->o.sync_tolerance_ms, "Max time offset when matching cameras")
                ->capture_default_str();
            app.add_option("--rate", a->o.control_rate_hz, "Control rate recorded in the metadata (Hz)")->capture_default_str();
            return [a] { return run_import(*a); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
