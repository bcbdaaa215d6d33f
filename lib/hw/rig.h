// dq/hw: the rig description (rig.yaml) — which robot backend, which devices on which ports, the
// calibration in use — and the device check behind `dq rig check`.
//
//   backend: sim                     # sim (the MuJoCo cell) | real (the devices below)
//   calibration: calib/20261217T...  # optional: a dq calibrate solve folder
//   control_hz: 10
//   sim: {width: 640, height: 480, wrist: true}          # sim backend's cameras (all optional)
//   arm: {driver: flexiv, serial: Rizon4-062077}          # real devices: any of these may be absent
//                                                         # (driver: emulated — arm.h — without an arm;
//                                                         #  log: FILE, every command it gets as JSON lines)
//   hand: {driver: rohand, port: /dev/ttyUSB0, node: 2}
//   glove: {driver: gforce, port: /dev/ttyACM0}
//   vr: {driver: webxr, port: 8443}  # optional: base_R (the controller's frame in the base, 9
//                                    # numbers row by row), scale (arm metres per controller metre)
//   spacemouse: {driver: spnav}      # instead of vr for the arm (spacemouse.h); port: spacenavd's
//                                    # socket if not libspnav's default; optional base_R as vr's
//   safety: {box_min: [0.2, -0.4, 0.0], box_max: [0.8, 0.4, 0.4], max_speed: 0.25,   # optional
//            max_angular_speed: 1.8}                                            # m/s, rad/s
//   cameras:
//     - {name: global_left, driver: realsense, serial: "750612070851"}   # width, height, fps: 640, 480, 30
//     - {name: global_right, driver: playback, source: data/ep_000003}   # a recording's camera (camera.h)
//   # any camera: max_image_age (s; default three frame periods): an older image stops the arm
//
// The file is read through one field table per part (core/config_table.h): unknown keys and values
// of the wrong type are refused naming the dotted key (e.g. "sim.bogus", "cameras[1].serial").
//
// Paths in the file (calibration, glove calibration, playback sources) are taken relative to the
// working directory.
//
// check_rig() connects to every device the file names, reads its state for a moment and reports,
// per device, the driver, the port, the measured rate and whether it answered. Drivers this build
// has: the sim cell (backend sim: arm, cameras and hand in one), the ROHand (Modbus-RTU), the
// gForce glove (serial), the SpaceMouse (spacenavd, through libspnav: its events are counted while
// the check runs), the emulated arm, playback cameras and, when CMake found librealsense2,
// RealSense cameras, and when it found the Flexiv RDK, the Flexiv arm. The WebXR controller is
// checked by dq rig xr, not here; a device this build has no driver for is reported as failed,
// naming what is missing.
#pragma once
#include <array>
#include <optional>
#include <string>
#include <vector>

namespace dq::hw {

// One device on a port or with a serial number; which fields matter depends on the driver.
struct DeviceSpec {
  std::string driver;       // flexiv | rohand | gforce | webxr | spnav | ...
  std::string port;         // serial device (rohand, gforce), TCP port (webxr) or socket (spnav)
  std::string serial;       // the device's serial number (flexiv)
  int node = 2;             // Modbus node id (rohand)
  int baud = 115200;        // serial speed (rohand)
  std::string calibration;  // per-operator calibration file (gforce; dq rig calibrate-glove)
  // vr, spacemouse: the input's axes in the robot base, a 3x3 matrix written row by row (9
  // numbers), orthonormal; a proper rotation (det +1) for vr, whose WebXR frame is right-handed,
  // and det -1 for spacemouse, whose libspnav frame is left-handed. Empty: the input's default,
  // the operator facing the robot's +x (xr_teleop.h, spacemouse.h).
  std::vector<double> base_R;
  double scale = 1;  // vr: arm motion per metre of controller motion, (0, 10]
  // vr: host names the page may be reached by besides localhost and 127.0.0.1 (the Host header
  // of every request is checked against them: a DNS-rebinding page is refused).
  std::vector<std::string> hosts;
  // arm (emulated): a file the arm appends every target, refusal and stop to, one JSON line each,
  // as it receives them (what a real arm would have been told; the fault-injection tests read it).
  std::string log;
};
template <class F>
void fields(DeviceSpec& d, F&& f) {
  f("driver", d.driver);
  f("port", d.port);
  f("serial", d.serial);
  f("node", d.node);
  f("baud", d.baud);
  f("calibration", d.calibration);
  f("base_R", d.base_R);
  f("scale", d.scale);
  f("hosts", d.hosts);
  f("log", d.log);
}

struct CameraSpec {
  std::string name;
  std::string driver = "realsense";  // realsense | playback
  std::string serial;  // realsense: the device (may be empty when exactly one is attached)
  std::string source;  // playback: the episode folder whose camera of this name is played;
                       // realsense: a .bag recording played instead of a device (camera.h)
  int width = 640, height = 480, fps = 30;  // realsense: the colour and depth streams
  // The oldest image the control loop acts on (seconds from the image's capture to the state read):
  // an older one stops the arm (a camera that stopped streaming). 0: three of the camera's frame
  // periods (realsense: 1 / fps; playback: the recording's).
  double max_image_age = 0;
  bool loop = true;  // playback: start again after the last frame (false: it goes silent there)
};
template <class F>
void fields(CameraSpec& c, F&& f) {
  f("name", c.name);
  f("driver", c.driver);
  f("serial", c.serial);
  f("source", c.source);
  f("width", c.width);
  f("height", c.height);
  f("fps", c.fps);
  f("max_image_age", c.max_image_age);
  f("loop", c.loop);
}

struct SimSpec {
  int width = 640, height = 480;
  bool wrist = true;  // the camera on the hand
};
template <class F>
void fields(SimSpec& s, F&& f) {
  f("width", s.width);
  f("height", s.height);
  f("wrist", s.wrist);
}

// Where the arm may go (base frame, metres) and how fast it may be moved; applied by dq deploy /
// dq eval (the safety filter's box and speed limits, whatever the control rate) and dq collect
// (the teleop target's box and speed). Every target the real backend sends is checked against the
// box once more (make_real_backend).
struct SafetySpec {
  std::vector<double> box_min, box_max;  // [x, y, z] each; box_min < box_max
  double max_speed = 0.25;               // m/s: the TCP target's speed (deploy, eval; collect's teleop)
  double max_angular_speed = 1.8;        // rad/s: the TCP target's rotation rate (deploy, eval)
};
template <class F>
void fields(SafetySpec& s, F&& f) {
  f("box_min", s.box_min);
  f("box_max", s.box_max);
  f("max_speed", s.max_speed);
  f("max_angular_speed", s.max_angular_speed);
}

// The box every arm target of a real rig must be in (base frame, metres): the rig's safety box, or
// without one the default workspace [0.2, -0.5, 0.0] .. [0.9, 0.5, 0.7] (which holds the commands'
// default boxes).
struct Workspace {
  std::array<double, 3> lo{0.2, -0.5, 0.0}, hi{0.9, 0.5, 0.7};
};

struct Rig {
  std::string path;                  // the file (not a key)
  std::string backend;               // sim | real
  std::string calibration;           // may be empty
  double control_hz = 10;
  SimSpec sim;
  std::optional<DeviceSpec> arm, hand, glove, vr, spacemouse;
  std::vector<CameraSpec> cameras;
  std::optional<SafetySpec> safety;  // absent: the commands' defaults
};
template <class F>
void fields(Rig& r, F&& f) {
  f("backend", r.backend);
  f("calibration", r.calibration);
  f("control_hz", r.control_hz);
  f("sim", r.sim);
  f("arm", r.arm);
  f("hand", r.hand);
  f("glove", r.glove);
  f("vr", r.vr);
  f("spacemouse", r.spacemouse);
  f("cameras", r.cameras);
  f("safety", r.safety);
}

Workspace workspace_of(const Rig& rig);

// Reads and validates rig.yaml; throws dq::Error(path, ...) naming the bad key or value.
Rig load_rig(const std::string& path);
Rig parse_rig(const std::string& yaml_text, const std::string& where);

struct DeviceStatus {
  std::string device;  // arm, hand, glove, vr, spacemouse, camera <name>, sim cell
  std::string driver, port;
  bool ok = false;
  double rate_hz = 0;  // reads per second measured during the check (0 when it failed)
  std::string detail;  // what was read, or why it failed (one line)
};

struct CheckOptions {
  double seconds = 0.5;  // how long each device is read
};

// Every device of the rig, in the file's order (the sim cell first for backend sim). Never throws
// for a device that fails: its status says why.
std::vector<DeviceStatus> check_rig(const Rig& rig, const CheckOptions& opt = {});

}  // namespace dq::hw
