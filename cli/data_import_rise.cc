// dq data import-rise: import a dataset in the public RISE real-world layout.
#include <cstdio>
#include <memory>
#include <sstream>

#include "cli/command.h"
#include "core/error.h"
#include "core/log.h"
#include "data_formats/import_rise.h"

namespace dq::cli {
namespace {

struct Opts {
  std::string root, out, inhand_cam_tcp;
  episode::RiseImportOptions o;
  std::vector<std::string> intrinsics, depth_scales;
};

std::vector<double> numbers_of(const std::string& s, const std::string& flag, const std::string& form) {
  std::vector<double> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (...) {
      throw UsageError(flag + " takes " + form + " (got '" + s + "')");
    }
  }
  return v;
}

int run_import(Opts& a) {
  for (const auto& s : a.intrinsics) {
    auto eq = s.find('=');
    if (eq == std::string::npos) throw UsageError("--intrinsics takes SERIAL=fx,fy,cx,cy (got '" + s + "')");
    auto v = numbers_of(s.substr(eq + 1), "--intrinsics", "SERIAL=fx,fy,cx,cy");
    if (v.size() != 4) throw UsageError("--intrinsics takes SERIAL=fx,fy,cx,cy (got '" + s + "')");
    a.o.intrinsics[s.substr(0, eq)] = {v[0], v[1], v[2], v[3]};
  }
  for (const auto& s : a.depth_scales) {
    auto eq = s.find('=');
    if (eq == std::string::npos) throw UsageError("--depth-scale takes SERIAL=metres_per_unit (got '" + s + "')");
    auto v = numbers_of(s.substr(eq + 1), "--depth-scale", "SERIAL=metres_per_unit");
    if (v.size() != 1 || !(v[0] > 0)) throw UsageError("--depth-scale takes SERIAL=metres_per_unit (got '" + s + "')");
    a.o.depth_scale[s.substr(0, eq)] = v[0];
  }
  if (!a.inhand_cam_tcp.empty()) {
    auto v = numbers_of(a.inhand_cam_tcp, "--inhand-cam-tcp", "16 comma-separated numbers (row-major 4x4)");
    if (v.size() != 16)
      throw UsageError("--inhand-cam-tcp takes 16 comma-separated numbers (row-major 4x4), got " +
                       std::to_string(v.size()));
    std::copy(v.begin(), v.end(), a.o.inhand_cam_tcp.begin());
  }
  for (const auto& s : a.o.cameras)
    if (std::find(a.o.skip_cameras.begin(), a.o.skip_cameras.end(), s) != a.o.skip_cameras.end())
      throw UsageError("camera " + s + " is given to both --camera and --skip-camera");
  auto r = episode::import_rise(a.root, a.out, a.o);
  for (const auto& w : r.warnings) log::warn("{}", w);
  log::info("imported {} episodes, {} frames into {}", r.episodes, r.frames, a.out);
  if (!r.split_file.empty()) log::info("RISE's train/val split: {} (train with --split rise)", r.split_file);
  if (r.unmatched_images) log::warn("{} camera frames had no partner within {} ms and were left out", r.unmatched_images,
                                    a.o.sync_tolerance_ms);
  return 0;
}

CommandSpec spec() {
  return {"data import-rise",
          "Import a dataset in the public RISE real-world layout",
          "Reads <root>/{train,val,all}/<demo>/ (metadata.json, timestamp.txt, cam_<serial>/color, depth,\n"
          "tcp, gripper_command) and <root>/calib/<timestamp>/ (extrinsics.npy, tcp.npy, optional\n"
          "intrinsics.npy), as RISE's training code reads them. The pickled .npy files are read by dq's\n"
          "own restricted reader: nothing in them is executed, and a pickle naming anything but numpy\n"
          "arrays and plain data is refused.\n"
          "Cameras: those given with --camera, else every calibrated global camera. The reference camera\n"
          "(time base, TCP and gripper streams) is the first --camera, else RISE's observation camera\n"
          "750612070851, else the lowest serial (with a warning). Extrinsics become each camera's base_T_cam through the in-hand camera's\n"
          "calibration (INHAND_CAM_TCP), as RISE's projector computes it. Intrinsics: --intrinsics, then\n"
          "calib intrinsics.npy, then RISE's built-in constants (a disagreement is reported).\n"
          "Frames end at metadata finish_time. A frame's arm action is the TCP pose measured at the next\n"
          "frame; its gripper action (derived/action_gripper.npy, metres) is the next frame's command\n"
          "/ 1000 · 0.095. 'dq train' trains such a dataset with a 1-D gripper action.",
          {"dq data import-rise rise_data/ -o dataset/ --task collect_cups",
           "dq data import-rise rise_data/ -o dataset/ --split every --camera 750612070851 "
           "--intrinsics 104122061850=910.1,910.3,640.2,360.5"},
          [](CLI::App& app) {
            auto a = std::make_shared<Opts>();
            app.add_option("root", a->root, "RISE dataset root (holds calib/ and the demo folders)")->required();
            app.add_option("-o,--out", a->out, "New dq dataset directory")->required();
            app.add_option("--task", a->o.task, "Task name for the episodes")->capture_default_str();
            app.add_option("--split", a->o.split,
                           "RISE folder: train, val, all, or every (train + val + demos only in all/, each once; "
                           "writes splits/rise.json)")
                ->capture_default_str()
                ->check(CLI::IsMember({"train", "val", "all", "every"}));
            app.add_option("--camera", a->o.cameras,
                           "Camera serial to import (repeatable; the first is the reference). Default: every "
                           "calibrated global camera, RISE's observation camera first");
            app.add_option("--skip-camera", a->o.skip_cameras, "Camera serial to leave out (repeatable)");
            app.add_option("--inhand-serial", a->o.inhand_serial, "Serial of the in-hand calibration camera")
                ->capture_default_str();
            app.add_option("--inhand-cam-tcp", a->inhand_cam_tcp,
                           "In-hand camera to TCP, 16 comma-separated numbers (row-major 4x4). Default: RISE's "
                           "INHAND_CAM_TCP");
            app.add_option("--intrinsics", a->intrinsics, "SERIAL=fx,fy,cx,cy (repeatable)");
            app.add_option("--depth-scale", a->depth_scales,
                           "SERIAL=metres per depth unit (repeatable; default 0.001, 0.00025 for serials with an 'f')");
            app.add_option("--sync-tolerance-ms", a->o.sync_tolerance_ms, "Max time offset when matching cameras")
                ->capture_default_str()
                ->check(positive);
            app.add_option("--rate", a->o.control_rate_hz, "Control rate recorded in the metadata (Hz)")
                ->capture_default_str()
                ->check(positive);
            return [a] { return run_import(*a); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
