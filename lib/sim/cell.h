// dq/sim: the robot cell — a table, the arm + hand (sim/robot.h), a task's objects and the
// cameras, simulated by MuJoCo at >= 500 Hz, commanded at the control rate (10-20 Hz) like
// a real arm controller: Cartesian TCP targets, rate-limited, solved by IK within joint
// limits and tracked by joint position servos with gravity compensation; hand joint targets
// tracked by the hand's position servos.
#pragma once
#include <mujoco/mujoco.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "data_formats/episode.h"
#include "sim/camera.h"
#include "sim/ik.h"
#include "sim/pose.h"
#include "sim/robot.h"

namespace dq::sim {

// MJCF fragments a task adds to the cell.
struct SceneSpec {
  std::string defaults, assets, worldbody, equality, actuators, contact;
  int extra_contacts = 0;  // expected additional contacts (e.g. many small balls)
};

struct CellOptions {
  double timestep = 0.002;   // physics step (s); 500 Hz
  double control_hz = 10.0;  // control rate
  std::vector<CameraSpec> cameras = default_cameras(640, 480, false);
  double max_lin_speed = 0.25;  // TCP rate limit (m/s)
  double max_ang_speed = 1.8;   // TCP rate limit (rad/s); also at most pi/16 per command
  double max_finger_speed = 3.0;  // hand joint rate limit (rad/s)
  bool allow_egl = true;        // false: ray-cast cameras
};

class Cell {
 public:
  Cell(const SceneSpec& scene, CellOptions opt);
  ~Cell();
  Cell(const Cell&) = delete;
  Cell& operator=(const Cell&) = delete;

  // The complete MJCF of a cell (what the constructor compiles).
  static std::string xml(const SceneSpec& scene, const CellOptions& opt);

  const mjModel* model() const { return m_; }
  mjData* data() { return d_; }
  const mjData* data() const { return d_; }
  const CellOptions& options() const { return opt_; }
  int substeps() const { return substeps_; }

  // Puts the arm at `q` (and the hand at `hand`), holds it there, and lets the scene settle
  // for `settle_s` seconds of simulated time.
  void reset(const std::array<double, kArmDof>& q, const std::array<double, kHandDof>& hand, double settle_s);

  // Commands for the next control period. The TCP target is rate-limited from the
  // previous command, then solved by IK.
  void command_tcp(const Pose& target);
  void command_hand(const std::array<double, kHandDof>& rad);
  // Advances one control period (substeps() physics steps): step_ramp(substeps()).
  void step();
  // Advances n physics steps while the joint setpoints ramp smoothly (smoothstep) from the
  // previous command to the last command_tcp()'s, as the arm's controller interpolates a new
  // target; a period with several targets (rotation sub-steps) ramps to each in turn.
  void step_ramp(int n);
  // Advances n physics steps with the current commands held.
  void step_physics(int n);

  double time() const { return d_->time; }
  Pose tcp() const;  // measured
  std::array<double, kArmDof> joints() const;
  std::array<double, kHandDof> hand() const;  // measured, kHandJointNames order (rad)
  const Pose& tcp_command() const { return tcp_cmd_; }
  const std::array<double, kHandDof>& hand_command() const { return hand_cmd_; }
  const std::array<double, kArmDof>& joint_command() const { return q_cmd_; }
  const IkResult& last_ik() const { return last_ik_; }
  const Ik& ik() const { return *ik_; }

  // Cameras, in options().cameras order. render() creates the renderer on first use (in
  // the calling thread/process).
  std::vector<RgbdFrame> render();
  // Camera i into caller-owned images, reused when they already have the camera's size (no
  // allocation then; the control loop's capture path). `state`: render this copy of the data
  // (mj_copyData of data()) instead of the live one, e.g. from a camera thread while physics
  // runs. The renderer belongs to the thread that first renders (EGL contexts are per thread):
  // render from one thread only, and call release_renderer() on it before it ends.
  void render_into(int i, cv::Mat& color, cv::Mat& depth, mjData* state = nullptr);
  void release_renderer();
  int num_cameras() const { return static_cast<int>(cam_ids_.size()); }
  std::vector<episode::CameraInfo> camera_infos() const;
  const Renderer* renderer() const { return renderer_.get(); }

  // Replaces the pixels of the model's 2D texture `name` (declared in the scene's assets, e.g.
  // as builtin="flat" of the same size) with `rgb` (CV_8UC3, RGB order, row 0 = the texture's
  // first row as MuJoCo stores it). Must be called before the first render (the renderer uploads
  // textures when it is created); throws dq::Error otherwise or on a size mismatch.
  void set_texture(const std::string& name, const cv::Mat& rgb);

  int body(const std::string& name) const;  // throws if missing
  int geom(const std::string& name) const;
  int joint(const std::string& name) const;
  int site(const std::string& name) const;
  // Is there a contact between a geom of body subtree `a_root` ... helpers for tasks:
  // number of active contacts between geom g and any geom whose body is in `bodies`.
  bool in_contact(int geom_a, int geom_b) const;

 private:
  void apply_substep(double alpha);
  const mjModel* m_ = nullptr;
  mjModel* mm_ = nullptr;
  mjData* d_ = nullptr;
  CellOptions opt_;
  int substeps_ = 1;
  std::unique_ptr<Ik> ik_;
  std::unique_ptr<Renderer> renderer_;
  std::vector<int> cam_ids_;
  std::array<int, kArmDof> arm_qadr_{}, arm_dadr_{}, arm_act_{};
  std::array<int, kHandDof> hand_qadr_{}, hand_act_{};
  std::array<double, kArmDof> q_cmd_{}, q_prev_{}, q_rest_{};
  std::array<double, kHandDof> hand_cmd_{}, hand_ctrl_{};
  Pose tcp_cmd_;
  IkResult last_ik_;
};

}  // namespace dq::sim
