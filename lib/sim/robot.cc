#include "sim/robot.h"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include <Eigen/Geometry>

namespace dq::sim {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

struct FingerSpec {
  const char* name;
  double y, l1, l2;
};
// Finger roots across the palm (index on +y), phalanx lengths (m).
constexpr FingerSpec kFingers[4] = {{"index", 0.0310, 0.042, 0.036},
                                    {"middle", 0.0105, 0.046, 0.038},
                                    {"ring", -0.0105, 0.043, 0.036},
                                    {"little", -0.0310, 0.036, 0.030}};
// Distal/proximal coupling of the linkage (distal angle = ratio * proximal angle).
constexpr double kFingerCoupling = 1.0;
constexpr double kThumbCoupling = 1.5;
// The thumb's chain: base (rotation joint about -z), proximal link tilted by kThumbTilt about x
// (flexion joint about x), distal link (coupled), tip; the fingers' proximal joints at z = kFingerRootZ.
const Eigen::Vector3d kThumbBase(0.014, -0.002, 0.055), kThumbProx(0, 0.020, 0.008), kThumbDist(0, 0.034, 0),
    kThumbTip(0, 0.030, 0);
constexpr double kThumbTilt = 0.6;
constexpr double kFingerRootZ = 0.12;

Eigen::Matrix3d rot_x(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).toRotationMatrix(); }
std::string v3(const Eigen::Vector3d& v) { return fmt::format("{:.4f} {:.4f} {:.4f}", v.x(), v.y(), v.z()); }
}  // namespace

Eigen::Vector3d tcp_in_hand() { return {0.048, 0.006, 0.135}; }

const std::array<JointRange, kArmDof>& arm_joint_limits() {
  // Flexiv Rizon 4: A1 ±160, A2 ±130, A3 ±170, A4 -107..+154, A5 ±170, A6 -80..+260 (we use
  // the part of it reachable with straight-link geometry), A7 ±170 degrees.
  static const std::array<JointRange, kArmDof> r = {{{-160 * kDeg, 160 * kDeg},
                                                     {-130 * kDeg, 130 * kDeg},
                                                     {-170 * kDeg, 170 * kDeg},
                                                     {-107 * kDeg, 154 * kDeg},
                                                     {-170 * kDeg, 170 * kDeg},
                                                     {-80 * kDeg, 260 * kDeg},
                                                     {-170 * kDeg, 170 * kDeg}}};
  return r;
}

const std::array<double, kArmDof>& arm_velocity_limits() {
  // Rizon 4 data sheet: 2.09 rad/s (A1-A4), 3.84 rad/s (A5-A7); the controller uses 60 %.
  static const std::array<double, kArmDof> v = {1.25, 1.25, 1.5, 1.5, 2.3, 2.3, 2.3};
  return v;
}

const std::array<JointRange, kHandDof>& hand_joint_ranges() {
  static const std::array<JointRange, kHandDof> r = [] {
    std::array<JointRange, kHandDof> out;
    for (int i = 0; i < kHandDof; ++i) {
      const auto& e = episode::rohand_default_ranges()[i];
      out[i] = {e.open_rad, e.bent_rad};
    }
    return out;
  }();
  return r;
}

const std::array<double, kArmDof>& arm_home() {
  static const std::array<double, kArmDof> q = {0.0, 0.35, 0.0, 1.55, 0.0, -1.24, 0.0};
  return q;
}

std::string robot_default_xml() {
  return R"(
    <default class="arm">
      <joint damping="6" armature="0.12" limited="true"/>
      <geom type="capsule" contype="2" conaffinity="0" group="1" material="arm_white"/>
      <position ctrllimited="true"/>
    </default>
    <default class="hand">
      <joint damping="0.04" armature="0.002" limited="true"/>
      <geom type="capsule" contype="1" conaffinity="1" condim="4" friction="1.3 0.02 0.001"
            solref="0.004 1" solimp="0.95 0.99 0.001" group="1" material="hand_dark"/>
      <position ctrllimited="true" forcelimited="true" forcerange="-1.0 1.0" kp="3"/>
    </default>)";
}

std::string robot_asset_xml() {
  return R"(
    <material name="arm_white" rgba="0.86 0.87 0.88 1" specular="0.3" shininess="0.4"/>
    <material name="arm_blue" rgba="0.20 0.35 0.65 1" specular="0.3"/>
    <material name="hand_dark" rgba="0.18 0.18 0.20 1" specular="0.2"/>
    <material name="hand_pad" rgba="0.35 0.35 0.38 1" specular="0.1"/>)";
}

std::string robot_body_xml(bool wrist_camera) {
  const auto& lim = arm_joint_limits();
  ArmGeometry g;
  auto range = [&](int i) { return fmt::format("{:.5f} {:.5f}", lim[i].lo, lim[i].hi); };
  std::string hand;
  // Hand: mount flange, palm, four coupled fingers, a two-actuator thumb.
  hand += R"(
              <body name="hand" pos="0 0 0">
                <inertial pos="0 0 0.07" mass="0.45" diaginertia="0.0008 0.0008 0.0004"/>
                <geom name="hand_mount" class="hand" type="cylinder" size="0.032 0.015" pos="0 0 0.015" material="arm_blue"/>
                <geom name="palm" class="hand" type="box" size="0.012 0.042 0.045" pos="0 0 0.075"/>
                <geom name="palm_pad" class="hand" type="box" size="0.002 0.038 0.040" pos="0.013 0 0.078" material="hand_pad"/>
)";
  hand += fmt::format("                <site name=\"{}\" pos=\"{}\" size=\"0.006\" group=\"4\" rgba=\"1 0 0 1\"/>\n", kTcpSite,
                      v3(tcp_in_hand()));
  if (wrist_camera)
    hand += R"(                <camera name="wrist" pos="0.045 0 0.01" xyaxes="0 1 0 0.94 0 -0.34" fovy="58"/>
)";
  for (const auto& f : kFingers) {
    hand += fmt::format(R"(
                <body name="{0}_prox_link" pos="0 {1:.4f} {4:.4f}">
                  <joint name="{0}_prox" class="hand" axis="0 1 0" range="0 1.57"/>
                  <geom name="{0}_prox_geom" class="hand" fromto="0 0 0 0 0 {2:.4f}" size="0.0085"/>
                  <body name="{0}_dist_link" pos="0 0 {2:.4f}">
                    <joint name="{0}_dist" class="hand" axis="0 1 0" range="0 1.60"/>
                    <geom name="{0}_dist_geom" class="hand" fromto="0 0 0 0 0 {3:.4f}" size="0.008" material="hand_pad"/>
                    <site name="{0}_tip" pos="0 0 {3:.4f}" size="0.004" group="4"/>
                  </body>
                </body>)",
                        f.name, f.y, f.l1, f.l2, kFingerRootZ);
  }
  hand += fmt::format(R"(
                <body name="thumb_base" pos="{base}">
                  <joint name="thumb_rot" class="hand" axis="0 0 -1" range="0 1.5708"/>
                  <geom name="thumb_meta_geom" class="hand" fromto="0 0 0 {prox}" size="0.010"/>
                  <body name="thumb_prox_link" pos="{prox}" euler="{tilt} 0 0">
                    <joint name="thumb_flex" class="hand" axis="1 0 0" range="0 0.63"/>
                    <geom name="thumb_prox_geom" class="hand" fromto="0 0 0 {dist}" size="0.0095"/>
                    <body name="thumb_dist_link" pos="{dist}">
                      <joint name="thumb_dist" class="hand" axis="1 0 0" range="0 1.0"/>
                      <geom name="thumb_dist_geom" class="hand" fromto="0 0 0 {tip}" size="0.0088" material="hand_pad"/>
                      <site name="thumb_tip" pos="{tip}" size="0.004" group="4"/>
                    </body>
                  </body>
                </body>
              </body>)",
                      fmt::arg("base", v3(kThumbBase)), fmt::arg("prox", v3(kThumbProx)), fmt::arg("dist", v3(kThumbDist)),
                      fmt::arg("tip", v3(kThumbTip)), fmt::arg("tilt", kThumbTilt));

  return fmt::format(R"(
    <body name="arm_base" pos="0 0 0">
      <geom name="arm_base_geom" class="arm" type="cylinder" size="0.075 0.04" pos="0 0 0.04" material="arm_blue"/>
      <body name="arm_link1" pos="0 0 0.08">
        <inertial pos="0 0 0.12" mass="3.5" diaginertia="0.03 0.03 0.01"/>
        <joint name="arm_j1" class="arm" axis="0 0 1" range="{r0}"/>
        <geom class="arm" fromto="0 0 0 0 0 {h1:.4f}" size="0.06"/>
        <body name="arm_link2" pos="0 0 {h1:.4f}">
          <inertial pos="0 0 0.1" mass="3.0" diaginertia="0.03 0.03 0.01"/>
          <joint name="arm_j2" class="arm" axis="0 1 0" range="{r1}"/>
          <geom class="arm" fromto="0 -0.065 0 0 0.065 0" size="0.058" material="arm_blue"/>
          <geom class="arm" fromto="0 0 0 0 0 {u2:.4f}" size="0.05"/>
          <body name="arm_link3" pos="0 0 {u2:.4f}">
            <inertial pos="0 0 0.08" mass="2.2" diaginertia="0.015 0.015 0.005"/>
            <joint name="arm_j3" class="arm" axis="0 0 1" range="{r2}"/>
            <geom class="arm" fromto="0 0 0 0 0 {u2:.4f}" size="0.047"/>
            <body name="arm_link4" pos="0 0 {u2:.4f}">
              <inertial pos="0 0 0.08" mass="1.8" diaginertia="0.01 0.01 0.003"/>
              <joint name="arm_j4" class="arm" axis="0 1 0" range="{r3}"/>
              <geom class="arm" fromto="0 -0.055 0 0 0.055 0" size="0.05" material="arm_blue"/>
              <geom class="arm" fromto="0 0 0 0 0 {f2:.4f}" size="0.042"/>
              <body name="arm_link5" pos="0 0 {f2:.4f}">
                <inertial pos="0 0 0.07" mass="1.4" diaginertia="0.008 0.008 0.002"/>
                <joint name="arm_j5" class="arm" axis="0 0 1" range="{r4}"/>
                <geom class="arm" fromto="0 0 0 0 0 {f2:.4f}" size="0.04"/>
                <body name="arm_link6" pos="0 0 {f2:.4f}">
                  <inertial pos="0 0 0.03" mass="1.0" diaginertia="0.004 0.004 0.002"/>
                  <joint name="arm_j6" class="arm" axis="0 -1 0" range="{r5}"/>
                  <geom class="arm" fromto="0 -0.048 0 0 0.048 0" size="0.042" material="arm_blue"/>
                  <body name="arm_link7" pos="0 0 0">
                    <inertial pos="0 0 0.04" mass="0.6" diaginertia="0.002 0.002 0.001"/>
                    <joint name="arm_j7" class="arm" axis="0 0 1" range="{r6}"/>
                    <geom class="arm" fromto="0 0 0 0 0 {fl:.4f}" size="0.036"/>
                    <body name="flange" pos="0 0 {fl:.4f}">
{hand}
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>)",
                     fmt::arg("r0", range(0)), fmt::arg("r1", range(1)), fmt::arg("r2", range(2)),
                     fmt::arg("r3", range(3)), fmt::arg("r4", range(4)), fmt::arg("r5", range(5)),
                     fmt::arg("r6", range(6)), fmt::arg("h1", g.shoulder_height - 0.08),
                     fmt::arg("u2", g.upper / 2), fmt::arg("f2", g.fore / 2), fmt::arg("fl", g.flange),
                     fmt::arg("hand", hand));
}

HandKeypoints hand_keypoints(const std::array<double, kHandDof>& q) {
  HandKeypoints k;
  // Thumb: q[0] flexion, q[5] rotation (about -z).
  const Eigen::Matrix3d Rr = Eigen::AngleAxisd(-q[5], Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Matrix3d Rp = rot_x(kThumbTilt) * rot_x(q[0]);
  const Eigen::Matrix3d Rd = Rp * rot_x(kThumbCoupling * q[0]);
  k.root[0] = kThumbBase;
  k.thumb_flex = kThumbBase + Rr * kThumbProx;
  k.distal[0] = kThumbBase + Rr * (kThumbProx + Rp * kThumbDist);
  k.tip[0] = kThumbBase + Rr * (kThumbProx + Rp * kThumbDist + Rd * kThumbTip);
  for (int f = 0; f < 4; ++f) {
    const double a = q[1 + f], b = (1 + kFingerCoupling) * q[1 + f];
    const FingerSpec& s = kFingers[f];
    k.root[1 + f] = Eigen::Vector3d(0, s.y, kFingerRootZ);
    k.distal[1 + f] = k.root[1 + f] + s.l1 * Eigen::Vector3d(std::sin(a), 0, std::cos(a));
    k.tip[1 + f] = k.distal[1 + f] + s.l2 * Eigen::Vector3d(std::sin(b), 0, std::cos(b));
  }
  return k;
}

std::array<double, 5> hand_digit_lengths() {
  std::array<double, 5> l{};
  l[0] = kThumbProx.norm() + kThumbDist.norm() + kThumbTip.norm();
  for (int f = 0; f < 4; ++f) l[1 + f] = kFingers[f].l1 + kFingers[f].l2;
  return l;
}

std::string robot_equality_xml() {
  std::string s;
  for (const auto& f : kFingers)
    s += fmt::format(
        "    <joint name=\"{0}_coupling\" joint1=\"{0}_dist\" joint2=\"{0}_prox\" polycoef=\"0 {1} 0 0 0\" "
        "solref=\"0.005 1\"/>\n",
        f.name, kFingerCoupling);
  s += fmt::format(
      "    <joint name=\"thumb_coupling\" joint1=\"thumb_dist\" joint2=\"thumb_flex\" polycoef=\"0 {} 0 0 0\" "
      "solref=\"0.005 1\"/>\n",
      kThumbCoupling);
  return s;
}

std::string robot_actuator_xml() {
  const auto& lim = arm_joint_limits();
  // Position servos on the arm joints (the controller adds gravity compensation), with the
  // Rizon 4's joint torque limits.
  const double kp[kArmDof] = {1800, 1800, 900, 900, 350, 350, 200};
  const double tau[kArmDof] = {123, 123, 64, 64, 39, 39, 39};
  std::string s;
  for (int i = 0; i < kArmDof; ++i)
    s += fmt::format(
        "    <position name=\"{0}_act\" class=\"arm\" joint=\"{0}\" kp=\"{1}\" ctrlrange=\"{2:.5f} {3:.5f}\" "
        "forcelimited=\"true\" forcerange=\"{4} {5}\"/>\n",
        kArmJointNames[i], kp[i], lim[i].lo, lim[i].hi, -tau[i], tau[i]);
  const auto& hr = hand_joint_ranges();
  for (int i = 0; i < kHandDof; ++i)
    s += fmt::format(
        "    <position name=\"{0}_act\" class=\"hand\" joint=\"{0}\" ctrlrange=\"{1:.5f} {2:.5f}\"{3}/>\n",
        kHandJointNames[i], hr[i].lo, hr[i].hi, i == 5 ? " kp=\"4\"" : "");
  return s;
}

}  // namespace dq::sim
