#include "sim/cell.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>

#include "core/error.h"

namespace dq::sim {

std::string Cell::xml(const SceneSpec& scene, const CellOptions& opt) {
  int offw = 64, offh = 64;
  bool wrist = false;
  std::string cams;
  for (size_t i = 0; i < opt.cameras.size(); ++i) {
    const auto& c = opt.cameras[i];
    offw = std::max(offw, c.width);
    offh = std::max(offh, c.height);
    if (c.wrist)
      wrist = true;
    else
      cams += camera_xml(c, c.name);
  }
  int njmax = 1500 + 6 * scene.extra_contacts, nconmax = 300 + scene.extra_contacts;
  return fmt::format(R"(<mujoco model="dq_cell">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="{ts}" cone="elliptic" impratio="5" iterations="60" tolerance="1e-8"/>
  <size njmax="{njmax}" nconmax="{nconmax}"/>
  <statistic extent="2.0" center="0.4 0 0.3"/>
  <visual>
    <global offwidth="{offw}" offheight="{offh}"/>
    <quality shadowsize="0" offsamples="0"/>
    <map znear="0.005" zfar="3"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
  </visual>
  <default>
    <geom solref="0.005 1"/>
{rdef}
{tdef}
  </default>
  <asset>
    <material name="floor" rgba="0.42 0.44 0.46 1"/>
    <material name="table" rgba="0.72 0.60 0.45 1" specular="0.1"/>
    <material name="leg" rgba="0.3 0.3 0.3 1"/>
{rasset}
{tasset}
  </asset>
  <worldbody>
    <light name="top" directional="true" pos="0.5 0 2.5" dir="0 0 -1" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1" castshadow="false"/>
    <light name="side" directional="true" pos="2 1 2" dir="-0.6 -0.3 -0.7" diffuse="0.2 0.2 0.2" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" material="floor" contype="1" conaffinity="1"/>
    <geom name="table" type="box" size="0.62 0.75 0.02" pos="0.42 0 -0.02" material="table" contype="1" conaffinity="1" friction="0.8 0.01 0.001"/>
    <geom name="table_leg" type="box" size="0.5 0.6 0.35" pos="0.42 0 -0.39" material="leg" contype="0" conaffinity="0"/>
{cams}
{robot}
{tbody}
  </worldbody>
  <contact>
{tcontact}
  </contact>
  <equality>
{requality}
{tequality}
  </equality>
  <actuator>
{ract}
{tact}
  </actuator>
</mujoco>
)",
                     fmt::arg("ts", opt.timestep), fmt::arg("njmax", njmax), fmt::arg("nconmax", nconmax),
                     fmt::arg("offw", offw), fmt::arg("offh", offh), fmt::arg("rdef", robot_default_xml()),
                     fmt::arg("tdef", scene.defaults), fmt::arg("rasset", robot_asset_xml()),
                     fmt::arg("tasset", scene.assets), fmt::arg("cams", cams),
                     fmt::arg("robot", robot_body_xml(wrist)), fmt::arg("tbody", scene.worldbody),
                     fmt::arg("tcontact", scene.contact), fmt::arg("requality", robot_equality_xml()),
                     fmt::arg("tequality", scene.equality), fmt::arg("ract", robot_actuator_xml()),
                     fmt::arg("tact", scene.actuators));
}

namespace {
mjModel* load_from_string(const std::string& xml) {
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const char* name = "dq_cell.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), name, static_cast<int>(xml.size())) != 0)
    throw dq::Error("MuJoCo: cannot allocate the model in the virtual file system");
  int idx = mj_findFileVFS(vfs.get(), name);
  std::memcpy(vfs->filedata[idx], xml.data(), xml.size());
  char err[1024] = {0};
  mjModel* m = mj_loadXML(name, vfs.get(), err, sizeof(err));
  mj_deleteVFS(vfs.get());
  if (!m) throw dq::Error(std::string("MuJoCo: the generated cell model does not compile: ") + err);
  return m;
}
}  // namespace

Cell::Cell(const SceneSpec& scene, CellOptions opt) : opt_(std::move(opt)) {
  if (!(opt_.timestep > 0 && opt_.timestep <= 0.002))
    throw dq::Error(fmt::format("physics timestep {} s: must be in (0, 0.002] (>= 500 Hz)", opt_.timestep));
  if (!(opt_.control_hz >= 1 && opt_.control_hz <= 100))
    throw dq::Error(fmt::format("control rate {} Hz: must be in [1, 100]", opt_.control_hz));
  substeps_ = std::max(1, static_cast<int>(std::lround(1.0 / (opt_.control_hz * opt_.timestep))));
  mm_ = load_from_string(xml(scene, opt_));
  m_ = mm_;
  d_ = mj_makeData(m_);
  ik_ = std::make_unique<Ik>(m_);
  for (int i = 0; i < kArmDof; ++i) {
    int j = joint(kArmJointNames[i]);
    arm_qadr_[i] = m_->jnt_qposadr[j];
    arm_dadr_[i] = m_->jnt_dofadr[j];
    arm_act_[i] = mj_name2id(m_, mjOBJ_ACTUATOR, (std::string(kArmJointNames[i]) + "_act").c_str());
    DQ_CHECK(arm_act_[i] >= 0);
  }
  for (int i = 0; i < kHandDof; ++i) {
    int j = joint(kHandJointNames[i]);
    hand_qadr_[i] = m_->jnt_qposadr[j];
    hand_act_[i] = mj_name2id(m_, mjOBJ_ACTUATOR, (std::string(kHandJointNames[i]) + "_act").c_str());
    DQ_CHECK(hand_act_[i] >= 0);
  }
  for (const auto& c : opt_.cameras) {
    int id = mj_name2id(m_, mjOBJ_CAMERA, c.wrist ? kWristCamera : c.name.c_str());
    if (id < 0) throw dq::Error("camera '" + c.name + "' missing from the model");
    cam_ids_.push_back(id);
  }
  q_rest_ = arm_home();
  reset(arm_home(), {}, 0.0);
}

Cell::~Cell() {
  renderer_.reset();
  if (d_) mj_deleteData(d_);
  if (mm_) mj_deleteModel(mm_);
}

int Cell::body(const std::string& name) const {
  int id = mj_name2id(m_, mjOBJ_BODY, name.c_str());
  if (id < 0) throw dq::Error("model has no body '" + name + "'");
  return id;
}
int Cell::geom(const std::string& name) const {
  int id = mj_name2id(m_, mjOBJ_GEOM, name.c_str());
  if (id < 0) throw dq::Error("model has no geom '" + name + "'");
  return id;
}
int Cell::joint(const std::string& name) const {
  int id = mj_name2id(m_, mjOBJ_JOINT, name.c_str());
  if (id < 0) throw dq::Error("model has no joint '" + name + "'");
  return id;
}
int Cell::site(const std::string& name) const {
  int id = mj_name2id(m_, mjOBJ_SITE, name.c_str());
  if (id < 0) throw dq::Error("model has no site '" + name + "'");
  return id;
}

void Cell::set_texture(const std::string& name, const cv::Mat& rgb) {
  int id = mj_name2id(m_, mjOBJ_TEXTURE, name.c_str());
  if (id < 0) throw dq::Error("model has no texture '" + name + "'");
  if (renderer_) throw dq::Error("texture '" + name + "': set_texture() after the first render has no effect");
  if (m_->tex_type[id] != mjTEXTURE_2D) throw dq::Error("texture '" + name + "' is not a 2d texture");
  if (rgb.type() != CV_8UC3 || rgb.cols != m_->tex_width[id] || rgb.rows != m_->tex_height[id])
    throw dq::Error(fmt::format("texture '{}' is {}x{} RGB, got a {}x{} image of type {}", name, m_->tex_width[id],
                                m_->tex_height[id], rgb.cols, rgb.rows, rgb.type()));
  mjtByte* dst = mm_->tex_rgb + m_->tex_adr[id];
  for (int r = 0; r < rgb.rows; ++r) std::memcpy(dst + size_t(3) * rgb.cols * r, rgb.ptr<unsigned char>(r), size_t(3) * rgb.cols);
}

bool Cell::in_contact(int a, int b) const {
  for (int i = 0; i < d_->ncon; ++i) {
    const mjContact& c = d_->contact[i];
    if ((c.geom1 == a && c.geom2 == b) || (c.geom1 == b && c.geom2 == a)) return true;
  }
  return false;
}

void Cell::reset(const std::array<double, kArmDof>& q, const std::array<double, kHandDof>& hand, double settle_s) {
  mj_resetData(m_, d_);
  for (int i = 0; i < kArmDof; ++i) d_->qpos[arm_qadr_[i]] = q[i];
  for (int i = 0; i < kHandDof; ++i) d_->qpos[hand_qadr_[i]] = hand[i];
  q_cmd_ = q_prev_ = q;
  hand_cmd_ = hand_ctrl_ = hand;
  mj_forward(m_, d_);
  tcp_cmd_ = tcp();
  last_ik_ = {};
  last_ik_.q = q;
  last_ik_.converged = true;
  apply_substep(1.0);
  int n = static_cast<int>(std::lround(settle_s / m_->opt.timestep));
  step_physics(n);
  d_->time = 0;
}

Pose Cell::tcp() const {
  int s = ik_ ? mj_name2id(m_, mjOBJ_SITE, kTcpSite) : -1;
  Pose p;
  p.p = Eigen::Map<const Eigen::Vector3d>(d_->site_xpos + 3 * s);
  Eigen::Matrix3d R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(d_->site_xmat + 9 * s);
  p.q = Eigen::Quaterniond(R).normalized();
  return p;
}

std::array<double, kArmDof> Cell::joints() const {
  std::array<double, kArmDof> q;
  for (int i = 0; i < kArmDof; ++i) q[i] = d_->qpos[arm_qadr_[i]];
  return q;
}

std::array<double, kHandDof> Cell::hand() const {
  std::array<double, kHandDof> h;
  for (int i = 0; i < kHandDof; ++i) h[i] = d_->qpos[hand_qadr_[i]];
  return h;
}

void Cell::command_tcp(const Pose& target_in) {
  const double dt = 1.0 / opt_.control_hz;
  Pose target = target_in;
  target.q.normalize();
  // Rate limit from the previous command.
  Eigen::Vector3d dp = target.p - tcp_cmd_.p;
  double max_dp = opt_.max_lin_speed * dt;
  if (dp.norm() > max_dp) dp *= max_dp / dp.norm();
  Eigen::Vector3d dr = rotation_error(tcp_cmd_.q, target.q);
  double max_dr = std::min(opt_.max_ang_speed * dt, std::numbers::pi / 16);
  if (dr.norm() > max_dr) dr *= max_dr / dr.norm();
  Pose cmd;
  cmd.p = tcp_cmd_.p + dp;
  cmd.q = (exp_rotation(dr) * tcp_cmd_.q).normalized();
  // Solve; if the joint step would exceed the velocity limits, shorten the Cartesian step
  // (keeping the TCP on its straight path) rather than scaling joints off the path.
  const auto& vl = arm_velocity_limits();
  IkResult r;
  double scale = 1.0;
  Pose step_cmd = cmd;
  for (int attempt = 0; attempt < 5; ++attempt) {
    r = ik_->solve(step_cmd, q_cmd_, q_rest_);
    scale = 1.0;
    for (int i = 0; i < kArmDof; ++i) {
      double step = std::abs(r.q[i] - q_cmd_[i]);
      if (step > vl[i] * dt) scale = std::min(scale, vl[i] * dt / step);
    }
    if (scale >= 1.0) break;
    double a = std::pow(0.5, attempt + 1);
    step_cmd.p = tcp_cmd_.p + a * (cmd.p - tcp_cmd_.p);
    step_cmd.q = tcp_cmd_.q.slerp(a, cmd.q);
  }
  q_prev_ = q_cmd_;
  for (int i = 0; i < kArmDof; ++i) q_cmd_[i] = q_cmd_[i] + scale * (r.q[i] - q_cmd_[i]);
  last_ik_ = r;
  // What the controller will actually reach: the forward kinematics of the joint command.
  tcp_cmd_ = (scale < 1.0 || !r.converged) ? ik_->fk(q_cmd_) : step_cmd;
}

void Cell::command_hand(const std::array<double, kHandDof>& rad) {
  const auto& hr = hand_joint_ranges();
  for (int i = 0; i < kHandDof; ++i) hand_cmd_[i] = std::clamp(rad[i], hr[i].lo, hr[i].hi);
}

void Cell::apply_substep(double alpha) {
  for (int i = 0; i < kArmDof; ++i) {
    d_->ctrl[arm_act_[i]] = q_prev_[i] + alpha * (q_cmd_[i] - q_prev_[i]);
    // Gravity (and Coriolis) compensation, as the arm's own controller does.
    d_->qfrc_applied[arm_dadr_[i]] = d_->qfrc_bias[arm_dadr_[i]];
  }
  const double max_step = opt_.max_finger_speed * m_->opt.timestep;
  for (int i = 0; i < kHandDof; ++i) {
    hand_ctrl_[i] += std::clamp(hand_cmd_[i] - hand_ctrl_[i], -max_step, max_step);
    d_->ctrl[hand_act_[i]] = hand_ctrl_[i];
  }
}

void Cell::step_physics(int n) {
  for (int k = 0; k < n; ++k) {
    apply_substep(1.0);
    mj_step(m_, d_);
  }
}

void Cell::step() { step_ramp(substeps_); }

void Cell::step_ramp(int n) {
  for (int k = 0; k < n; ++k) {
    // Joint setpoints ramp smoothly from the previous command to the new one.
    double s = double(k + 1) / n;
    apply_substep(s * s * (3 - 2 * s));
    mj_step(m_, d_);
  }
  q_prev_ = q_cmd_;
}

std::vector<RgbdFrame> Cell::render() {
  if (!renderer_) renderer_ = make_renderer(m_, opt_.allow_egl);
  std::vector<RgbdFrame> out;
  out.reserve(cam_ids_.size());
  for (size_t i = 0; i < cam_ids_.size(); ++i) {
    const auto& c = opt_.cameras[i];
    out.push_back(renderer_->render(d_, cam_ids_[i], c.width, c.height, m_->cam_fovy[cam_ids_[i]]));
  }
  return out;
}

void Cell::render_into(int i, cv::Mat& color, cv::Mat& depth, mjData* state) {
  if (!renderer_) renderer_ = make_renderer(m_, opt_.allow_egl);
  const auto& c = opt_.cameras.at(static_cast<size_t>(i));
  renderer_->render_into(state ? state : d_, cam_ids_[i], c.width, c.height, m_->cam_fovy[cam_ids_[i]], color, depth);
}

void Cell::release_renderer() { renderer_.reset(); }

std::vector<episode::CameraInfo> Cell::camera_infos() const {
  std::vector<episode::CameraInfo> v;
  for (size_t i = 0; i < cam_ids_.size(); ++i) {
    const auto& c = opt_.cameras[i];
    episode::CameraInfo ci;
    ci.name = c.name;
    ci.serial = fmt::format("sim-{}", i);
    ci.model = c.model + " (mujoco)";
    ci.width = c.width;
    ci.height = c.height;
    ci.K = intrinsics(c.width, c.height, m_->cam_fovy[cam_ids_[i]]).K;
    ci.depth_scale = 0.001;
    ci.base_T_cam = base_T_cam(d_, cam_ids_[i]);
    v.push_back(ci);
  }
  return v;
}

}  // namespace dq::sim
