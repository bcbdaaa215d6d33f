// dq/hw: the robot as the control loop sees it — RGB-D cameras with timestamps, the arm's TCP
// streamed in the base frame, the hand's joint targets — behind one interface, so `dq deploy`
// and `dq eval` run the same code on the simulated cell and on real hardware.
//
// Threading: the control loop calls everything from one thread, except safe_stop(), which the
// watchdog or a signal handler's thread may call at any time.
//
// Allocation: after the first tick, capture() (into the same frames), read_state() (into the
// same RobotState), command() and advance() of the sim backend allocate nothing; real drivers
// must keep that property (the control loop's allocation test checks it for sim).
#pragma once
#include <array>
#include <map>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "data_formats/episode.h"
#include "hw/rig.h"

namespace dq::hw {

struct RobotState {
  double stamp = 0;                           // seconds (backend clock)
  std::array<double, 7> tcp{0, 0, 0, 1, 0, 0, 0};  // base frame, x y z qw qx qy qz
  std::vector<double> joints;
  std::array<double, episode::kHandDof> hand{};     // rad, ROHand order
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string name() const = 0;
  // Metadata for recordings: cameras (intrinsics, extrinsics), robot, hand, control rate, task.
  virtual episode::Meta describe() const = 0;
  double control_hz() const { return describe().control_rate_hz; }

  // Fills one frame per camera (buffers are reused between calls) and the capture time.
  virtual void capture(std::vector<episode::CameraFrame>& frames, double* stamp) = 0;
  // Each camera's own capture stamp for the images of the last capture() (the clock of
  // RobotState::stamp, seconds), one per camera, into a caller-owned array; false when the
  // backend does not measure them (sim renders the images from the state itself).
  virtual bool image_stamps(std::array<double, episode::kMaxCameras>* stamps) const {
    (void)stamps;
    return false;
  }
  // Each camera's image nearest in time to `stamp` (a RobotState::stamp) among the last few it
  // holds (camera.h), into one frame per camera, as capture() fills them; image_stamps() then
  // gives the chosen images' stamps. For a recording that pairs each state with the images taken
  // nearest to it, called after those images had time to arrive (teleop_session.h). False, and
  // nothing filled, when the backend has no image stamps (sim renders the images from the state).
  virtual bool capture_nearest(double stamp, std::vector<episode::CameraFrame>& frames) {
    (void)stamp, (void)frames;
    return false;
  }
  // How many frames each camera has delivered so far (its rate is the change over time), as of
  // the last capture; false when the backend does not count them.
  virtual bool images_received(std::array<int64_t, episode::kMaxCameras>* counts) const {
    (void)counts;
    return false;
  }
  // The oldest image each camera may give the control loop (seconds from its capture stamp to the
  // state read, image_stamps()), one per camera; false when the backend does not stamp images. The
  // control loop checks every tick and stops the arm naming the camera (deploy/control_loop.h).
  virtual bool image_age_limits(std::array<double, episode::kMaxCameras>* limits) const {
    (void)limits;
    return false;
  }
  virtual RobotState state() = 0;
  // state() into a caller-owned struct, reusing its joints vector: no allocation once sized
  // (the control loop's path; backends override it, the default copies state()).
  virtual void read_state(RobotState& s) { s = state(); }
  // Targets for the coming control period: a TCP pose path (sub-steps sent in order; the last
  // is the period's target) and the hand's joint targets.
  virtual void command(const std::vector<std::array<double, 7>>& tcp_path, const std::array<double, 6>& hand) = 0;
  // Waits for (real) or simulates (sim) the rest of the control period.
  virtual void advance() = 0;
  // Stops the arm where it is and holds it; idempotent; safe from any thread.
  virtual void safe_stop() = 0;
  virtual bool stopped() const = 0;

  // Task outcome where the backend can judge it (simulation): the task's phases with their
  // success so far, and whether the task is over (all phases, or its time limit).
  virtual std::vector<episode::Phase> phases() const { return {}; }
  virtual bool task_over() const { return false; }
};

struct SimBackendOptions {
  std::string task = "pick_place";
  uint64_t seed = 0;        // object placement
  int width = 320, height = 240;
  double control_hz = 10;
  bool allow_egl = true;    // false: ray-cast cameras
  double time_limit = 0;    // 0: the task's own
  // Real-time pacing: advance() sleeps until the control period's boundary (wall clock), as a
  // real robot's period would pass, so the simulated robot does not wait for anything the loop
  // does off its thread (asynchronous inference). Off: the simulation runs as fast as the loop.
  // A period already overrun is not made up: the next boundary is one period after now.
  bool realtime = false;
  // A calibration's extrinsics (dq calibrate), by camera name: describe() reports these instead
  // of the cell's true ones — as a real rig knows its cameras only through a calibration — and
  // cites `calibration` in the metadata (extra.calibration). Rendering is unchanged. Every fixed
  // camera of the cell must be given; empty = the true extrinsics.
  std::map<std::string, std::array<double, 16>> base_T_cam;
  nlohmann::json calibration;
};

// The MuJoCo cell with a task (lib/sim).
std::unique_ptr<Backend> make_sim_backend(const SimBackendOptions& opt);

struct RealBackendOptions {
  Rig rig;  // backend: real, with an arm, a hand and at least one camera
  // A calibration's extrinsics by camera name (every camera of the rig), and its citation
  // (extra.calibration); empty = the cameras' own (a playback camera's: the recording's).
  std::map<std::string, std::array<double, 16>> base_T_cam;
  nlohmann::json calibration;
};

// The rig's devices (rig.h): its arm (arm.h), ROHand (rohand.h) and cameras (camera.h), paced to
// the wall clock at the rig's control_hz. command()'s path is streamed to the arm at equal
// fractions of the period; the hand's targets are written when they change; safe_stop() stops
// the arm. A device that fails throws dq::Error naming it (the control loop then stops the arm).
// command() is the one place every arm and hand target of a rig passes through (deploy, eval and
// collect alike), and it checks them before any reaches a driver: every pose finite, its
// quaternion of unit length (within 1e-3; sent normalised) and its position inside the rig's
// workspace (rig.h workspace_of; 1e-9 m of rounding allowed); every hand joint finite. Anything
// else is refused: the arm is stopped and dq::Error("arm" / "hand", the values) thrown; nothing of
// that command is sent. image_age_limits(): the camera's max_image_age, else three of its frame
// periods.
// No task outcome: phases() is empty (on the rig, the operator scores trials).
std::unique_ptr<Backend> make_real_backend(const RealBackendOptions& opt);

}  // namespace dq::hw
