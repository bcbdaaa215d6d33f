// dq/calib: the rig description (rig.yaml) as far as calibration needs it — which backend provides
// the cameras and the arm. Only the simulated cell exists today; real drivers (issue 15) will add
// backends behind the same file.
//
//   backend: sim                 # sim | real
//   calibration: path/to/folder  # optional: the calibration folder in use (dq calibrate solve's output)
//   sim: {width: 640, height: 480, wrist: true}   # sim backend only (all optional)
//   cameras: [{name: global_left, serial: ...}]   # real backend: the cameras (not used by sim)
//   arm: {...}                                    # real backend (not used by sim)
#pragma once
#include <string>

#include <nlohmann/json.hpp>

namespace dq::calib {

struct Rig {
  std::string path;
  std::string backend;      // "sim"
  std::string calibration;  // may be empty
  int width = 640, height = 480;
  bool wrist = true;
  nlohmann::json raw;
};

// Reads and validates rig.yaml; throws dq::Error(path, ...) naming the bad key or value, and for a
// backend this build cannot drive (only "sim" exists; "real" needs the drivers of issue 15).
Rig load_rig(const std::string& path);

}  // namespace dq::calib
