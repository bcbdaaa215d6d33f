#include "hw/rig.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <thread>

#include <Eigen/Core>
#include <Eigen/LU>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "core/config.h"
#include "core/config_table.h"
#include "core/error.h"
#include "core/fs.h"
#include "hw/arm.h"
#include "hw/backend.h"
#include "hw/camera.h"
#include "hw/glove.h"
#include "hw/spacemouse.h"
#include "hw/rohand.h"

namespace dq::hw {

namespace {
using clock_type = std::chrono::steady_clock;

double seconds_since(clock_type::time_point t0) {
  return std::chrono::duration<double>(clock_type::now() - t0).count();
}

// One line for a failure: "<where>: <what>" for dq::Error (the port or file), else what().
std::string describe(const std::exception& e) {
  if (const auto* d = dynamic_cast<const Error*>(&e); d && !d->where().empty()) return d->where() + ": " + d->what();
  return e.what();
}

void check_device(const std::string& where, const std::string& what, const DeviceSpec& d,
                  const std::vector<std::string>& drivers) {
  if (d.driver.empty()) throw Error(where, fmt::format("{}: 'driver' missing ({})", what, fmt::join(drivers, ", ")));
  if (std::find(drivers.begin(), drivers.end(), d.driver) == drivers.end())
    throw Error(where, fmt::format("{}: driver '{}' unknown ({})", what, d.driver, fmt::join(drivers, ", ")));
}

// base_R and scale belong to the arm inputs: base_R orthonormal with the determinant of the input's
// handedness (+1 vr, -1 spacemouse), scale in (0, 10] (vr).
void check_input_frame(const std::string& where, const std::string& what, const DeviceSpec& d) {
  const bool input = what == "vr" || what == "spacemouse";
  if (!d.base_R.empty() && !input) throw Error(where, fmt::format("{}: 'base_R' is for the arm inputs (vr, spacemouse)", what));
  if (d.scale != 1 && what != "vr") throw Error(where, fmt::format("{}: 'scale' is for vr", what));
  if (!d.hosts.empty() && what != "vr") throw Error(where, fmt::format("{}: 'hosts' is for vr", what));
  if (!d.log.empty() && !(what == "arm" && d.driver == "emulated"))
    throw Error(where, fmt::format("{}: 'log' is for the emulated arm", what));
  for (const auto& h : d.hosts)
    if (h.empty() || h.size() > 253 ||
        !std::all_of(h.begin(), h.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-'; }))
      throw Error(where, fmt::format("{}: host '{}' is not a host name (letters, digits, '.', '-')", what, h.substr(0, 64)));
  if (!(d.scale > 0 && d.scale <= 10)) throw Error(where, fmt::format("{}: scale {} must be in (0, 10]", what, d.scale));
  if (d.base_R.empty()) return;
  if (d.base_R.size() != 9)
    throw Error(where, fmt::format("{}: base_R has {} numbers; it is a 3x3 matrix written row by row (9)", what, d.base_R.size()));
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(d.base_R.data());
  const double worst = (R * R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (worst > 1e-3)
    throw Error(where, fmt::format("{}: base_R is not orthonormal (rows' dot products off by up to {:.3g}): its rows are "
                                   "the base's x, y, z in the input's axes",
                                   what, worst));
  const double det = R.determinant();
  const double want = what == "vr" ? 1.0 : -1.0;
  if (std::abs(det - want) > 1e-3)
    throw Error(where, fmt::format("{}: base_R has determinant {:.0f}; it must be {:+.0f} ({})", what, det, want,
                                   what == "vr" ? "WebXR's frame and the base are both right-handed"
                                                : "libspnav's frame is left-handed, the base right-handed"));
}

DeviceStatus check_sim(const Rig& rig, const CheckOptions& opt) {
  DeviceStatus s{"sim cell", "mujoco", "-", false, 0, ""};
  try {
    SimBackendOptions so;
    so.width = rig.sim.width;
    so.height = rig.sim.height;
    so.control_hz = rig.control_hz;
    auto b = make_sim_backend(so);
    const auto meta = b->describe();
    std::vector<episode::CameraFrame> frames;
    double stamp = 0;
    int n = 0;
    const auto t0 = clock_type::now();
    do {
      b->capture(frames, &stamp);
      ++n;
    } while (seconds_since(t0) < opt.seconds);
    s.rate_hz = n / seconds_since(t0);
    s.ok = true;
    s.detail = fmt::format("{} cameras, {} arm joints", meta.cameras.size(), b->state().joints.size());
  } catch (const std::exception& e) {
    s.detail = describe(e);
  }
  return s;
}

DeviceStatus check_rohand(const DeviceSpec& d, const CheckOptions& opt) {
  DeviceStatus s{"hand", d.driver, d.port, false, 0, ""};
  try {
    RoHandOptions ro;
    ro.node_id = d.node;
    ro.baud = d.baud;
    RoHand hand(d.port, ro);
    int n = 0;
    RoHandState st;
    const auto t0 = clock_type::now();
    do {
      st = hand.read();
      ++n;
    } while (seconds_since(t0) < opt.seconds);
    s.rate_hz = n / seconds_since(t0);
    s.ok = true;
    s.detail = fmt::format("protocol {}.{}, thumb {:.1f} deg ({})", hand.protocol_version() >> 8,
                           hand.protocol_version() & 0xFF, st.angle_rad[0] * 180 / M_PI, rohand_status_name(st.status[0]));
  } catch (const std::exception& e) {
    s.detail = describe(e);
  }
  return s;
}

DeviceStatus check_glove(const DeviceSpec& d, const CheckOptions& opt) {
  DeviceStatus s{"glove", d.driver, d.port, false, 0, ""};
  try {
    if (!d.calibration.empty()) GloveCalibration::load(d.calibration);  // a bad file fails the check
    Glove g(d.port);
    GloveFrame f;
    // Frames queued before the port was opened would inflate the rate: drain them first.
    const auto w0 = clock_type::now();
    while (seconds_since(w0) < 0.1) g.read(&f, 0.1);
    int n = 0;
    const auto t0 = clock_type::now();
    while (seconds_since(t0) < opt.seconds)
      if (g.read(&f, opt.seconds)) ++n;
    if (n == 0) {
      s.detail = fmt::format("no valid frame in {:.1f} s ({} with a bad LRC, {} malformed)", opt.seconds,
                             g.parser().bad_lrc(), g.parser().malformed());
      return s;
    }
    s.rate_hz = n / seconds_since(t0);
    s.ok = true;
    s.detail = fmt::format("raw {}{}", fmt::join(f.raw, " "), d.calibration.empty() ? ", no operator calibration" : "");
  } catch (const std::exception& e) {
    s.detail = describe(e);
  }
  return s;
}

DeviceStatus check_spacemouse(const DeviceSpec& d, const CheckOptions& opt) {
  DeviceStatus s{"spacemouse", d.driver, d.port.empty() ? "(libspnav's default)" : d.port, false, 0, ""};
  try {
    SpaceMouse m(d.port);
    SpaceMouseEvent e;
    int n = 0;
    const auto t0 = clock_type::now();
    while (seconds_since(t0) < opt.seconds) {
      if (m.poll(&e))
        ++n;
      else
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    s.rate_hz = n / seconds_since(t0);
    s.ok = true;
    s.detail = fmt::format("{}protocol v{}, {} events{}", m.device_name().empty() ? "" : m.device_name() + ", ",
                           m.protocol(), n, n == 0 ? " (move the puck to see its rate)" : "");
  } catch (const std::exception& e) {
    s.detail = describe(e);
  }
  return s;
}

DeviceStatus check_arm(const Rig& rig, const CheckOptions& opt) {
  DeviceStatus s{"arm", rig.arm->driver, rig.arm->serial.empty() ? "-" : rig.arm->serial, false, 0, ""};
  try {
    auto arm = make_arm(*rig.arm, rig.path);
    ArmState st;
    int n = 0;
    const auto t0 = clock_type::now();
    do {
      arm->read(st);
      ++n;
    } while (seconds_since(t0) < opt.seconds);
    s.rate_hz = n / seconds_since(t0);
    s.ok = true;
    s.detail = fmt::format("{}, TCP at {:.3f} {:.3f} {:.3f} m", arm->model(), st.tcp[0], st.tcp[1], st.tcp[2]);
  } catch (const std::exception& e) {
    s.detail = describe(e);
  }
  return s;
}

DeviceStatus check_camera(const Rig& rig, const CameraSpec& c, const CheckOptions& opt) {
  DeviceStatus s{"camera " + c.name, c.driver, !c.source.empty() ? c.source : c.serial, false, 0, ""};
  try {
    auto cam = make_camera(c, rig.path);
    episode::CameraFrame f;
    double stamp = 0;
    const int64_t first = cam->grab(f, &stamp);
    int64_t last = first;
    const auto t0 = clock_type::now();
    while (seconds_since(t0) < opt.seconds) {
      last = cam->grab(f, &stamp);
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    s.rate_hz = (last - first) / seconds_since(t0);
    s.ok = last > first;
    const auto& in = cam->info();
    s.detail = s.ok ? fmt::format("{}x{}, fx {:.1f}", in.width, in.height, in.K[0])
                    : fmt::format("no new frame in {:.1f} s", opt.seconds);
  } catch (const std::exception& e) {
    s.detail = describe(e);
  }
  return s;
}

}  // namespace

Rig parse_rig(const std::string& text, const std::string& where) {
  nlohmann::json j = config::parse_yaml(text, where);
  if (!j.is_object()) throw Error(where, "a rig file is a YAML map (backend: ..., cameras: ...)");
  // A TCP port is written as a number (vr: {port: 8443}); the field holds serial devices too.
  for (const char* dev : {"arm", "hand", "glove", "vr"})
    if (j.contains(dev) && j[dev].is_object() && j[dev].contains("port") && j[dev]["port"].is_number_integer())
      j[dev]["port"] = std::to_string(j[dev]["port"].get<int64_t>());
  Rig r;
  config_table::from_json(j, r, where);
  r.path = where;
  if (r.backend.empty()) throw Error(where, "backend: missing (sim or real)");
  if (r.backend != "sim" && r.backend != "real") throw Error(where, fmt::format("backend '{}': unknown (sim or real)", r.backend));
  if (r.sim.width < 64 || r.sim.height < 48 || r.sim.width > 4096 || r.sim.height > 4096)
    throw Error(where, fmt::format("sim: camera size {}x{} out of range (64x48 .. 4096x4096)", r.sim.width, r.sim.height));
  if (!(r.control_hz > 0 && r.control_hz <= 1000)) throw Error(where, fmt::format("control_hz {} must be in (0, 1000]", r.control_hz));
  if (r.arm) check_device(where, "arm", *r.arm, {"flexiv", "emulated"});
  if (r.hand) check_device(where, "hand", *r.hand, {"rohand"});
  if (r.glove) check_device(where, "glove", *r.glove, {"gforce"});
  if (r.vr) check_device(where, "vr", *r.vr, {"webxr"});
  if (r.spacemouse) check_device(where, "spacemouse", *r.spacemouse, {"spnav"});
  for (const auto& [what, d] : {std::pair{"arm", &r.arm}, {"hand", &r.hand}, {"glove", &r.glove}, {"vr", &r.vr},
                                {"spacemouse", &r.spacemouse}})
    if (*d) check_input_frame(where, what, **d);
  for (const auto* d : {&r.hand, &r.glove})
    if (*d && (*d)->port.empty()) throw Error(where, fmt::format("{}: 'port' missing", d == &r.hand ? "hand" : "glove"));
  std::vector<std::string> names;
  for (size_t i = 0; i < r.cameras.size(); ++i) {
    const auto& c = r.cameras[i];
    if (c.name.empty()) throw Error(where, fmt::format("cameras[{}]: 'name' missing", i));
    if (std::find(names.begin(), names.end(), c.name) != names.end())
      throw Error(where, fmt::format("cameras[{}]: name '{}' repeats", i, c.name));
    names.push_back(c.name);
    if (c.driver != "realsense" && c.driver != "playback")
      throw Error(where, fmt::format("cameras[{}]: driver '{}' unknown (realsense, playback)", i, c.driver));
    if (c.width < 64 || c.height < 48 || c.width > 4096 || c.height > 4096 || c.fps < 1 || c.fps > 300)
      throw Error(where, fmt::format("cameras[{}]: {}x{} at {} fps out of range (64x48 .. 4096x4096, 1 .. 300 fps)", i,
                                     c.width, c.height, c.fps));
    if (!(c.max_image_age >= 0 && c.max_image_age <= 10))
      throw Error(where, fmt::format("cameras[{}]: max_image_age {} s must be in [0, 10] (0: three frame periods)", i,
                                     c.max_image_age));
    if (!c.loop && c.driver != "playback") throw Error(where, fmt::format("cameras[{}]: 'loop' is for playback", i));
    if (c.driver == "playback" && c.source.empty())
      throw Error(where, fmt::format("cameras[{}]: driver playback needs 'source' (an episode folder)", i));
    if (c.driver == "realsense" && !c.source.empty() && !c.source.ends_with(".bag"))
      throw Error(where, fmt::format("cameras[{}]: a realsense source is a RealSense recording (.bag), not {}", i, c.source));
  }
  if (r.safety) {
    const auto& b = *r.safety;
    if (b.box_min.size() != 3 || b.box_max.size() != 3)
      throw Error(where, "safety: box_min and box_max are [x, y, z] (metres, base frame)");
    for (int k = 0; k < 3; ++k)
      if (!(b.box_min[k] < b.box_max[k]))
        throw Error(where, fmt::format("safety: box_min[{0}] {1} must be below box_max[{0}] {2}", k, b.box_min[k], b.box_max[k]));
    if (!(b.max_speed > 0 && b.max_speed <= 2)) throw Error(where, fmt::format("safety: max_speed {} must be in (0, 2] m/s", b.max_speed));
    if (!(b.max_angular_speed > 0 && b.max_angular_speed <= 2 * M_PI))
      throw Error(where, fmt::format("safety: max_angular_speed {} must be in (0, 6.28] rad/s", b.max_angular_speed));
  }
  if (r.backend == "real" && !r.arm && r.cameras.empty() && !r.hand)
    throw Error(where, "backend real names no device (arm, hand, cameras)");
  return r;
}

Workspace workspace_of(const Rig& rig) {
  Workspace w;
  if (rig.safety && rig.safety->box_min.size() == 3 && rig.safety->box_max.size() == 3)
    for (int k = 0; k < 3; ++k) w.lo[k] = rig.safety->box_min[k], w.hi[k] = rig.safety->box_max[k];
  return w;
}

Rig load_rig(const std::string& path) {
  if (!std::filesystem::exists(path)) throw Error(path, "no such rig file");
  return parse_rig(fs::read_file(path), path);
}

std::vector<DeviceStatus> check_rig(const Rig& rig, const CheckOptions& opt) {
  std::vector<DeviceStatus> out;
  if (rig.backend == "sim") out.push_back(check_sim(rig, opt));
  if (rig.arm) out.push_back(check_arm(rig, opt));
  if (rig.hand) out.push_back(check_rohand(*rig.hand, opt));
  if (rig.glove) out.push_back(check_glove(*rig.glove, opt));
  if (rig.vr)  // the controller answers only once the operator opens the page in the headset
    out.push_back({"vr", rig.vr->driver, rig.vr->port.empty() ? "-" : rig.vr->port, false, 0,
                   rig.vr->driver == "webxr" ? "not checked here: run dq rig xr and open its page in the headset"
                                             : fmt::format("no '{}' driver in this build", rig.vr->driver)});
  if (rig.spacemouse) out.push_back(check_spacemouse(*rig.spacemouse, opt));
  for (const auto& c : rig.cameras) out.push_back(check_camera(rig, c, opt));
  return out;
}

}  // namespace dq::hw
