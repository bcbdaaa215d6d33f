#include "calib/rig.h"

#include <fmt/format.h>

#include <filesystem>

#include "core/config.h"
#include "core/error.h"

namespace dq::calib {

Rig load_rig(const std::string& path) {
  if (!std::filesystem::exists(path)) throw dq::Error(path, "no such rig file");
  Rig r;
  r.path = path;
  r.raw = config::load_yaml(path);
  const auto& j = r.raw;
  if (!j.is_object()) throw dq::Error(path, "a rig file is a YAML map (backend: ..., cameras: ...)");
  const nlohmann::json schema = {{"backend", ""},    {"calibration", ""}, {"sim", {{"width", 0}, {"height", 0}, {"wrist", false}}},
                                 {"cameras", nullptr}, {"arm", nullptr},  {"hand", nullptr},
                                 {"control_hz", 0},  {"safety", nullptr}, {"inputs", nullptr}};
  for (const auto& [k, v] : j.items())
    if (!schema.contains(k)) throw dq::Error(path, fmt::format("unknown key '{}'", k));
  if (j.contains("sim")) config::check_keys(j["sim"], schema["sim"], path, "sim");
  if (!j.contains("backend") || !j["backend"].is_string()) throw dq::Error(path, "backend: missing (sim or real)");
  r.backend = j["backend"].get<std::string>();
  if (r.backend == "real")
    throw dq::Error(path, "backend 'real': the real-rig drivers (arm, cameras) are not implemented in this build yet "
                          "(issue 15); only 'sim' is available");
  if (r.backend != "sim") throw dq::Error(path, fmt::format("backend '{}': unknown (sim or real)", r.backend));
  r.calibration = j.value("calibration", "");
  if (j.contains("sim")) {
    const auto& s = j["sim"];
    r.width = s.value("width", r.width);
    r.height = s.value("height", r.height);
    r.wrist = s.value("wrist", r.wrist);
  }
  if (r.width < 64 || r.height < 48 || r.width > 4096 || r.height > 4096)
    throw dq::Error(path, fmt::format("sim: camera size {}x{} out of range (64x48 .. 4096x4096)", r.width, r.height));
  return r;
}

}  // namespace dq::calib
