// dq/sim: the simulated robot — a 7-DoF arm with the Flexiv Rizon 4's reach and joint
// limits, and a six-actuator hand with the ROHand's actuation, as MJCF built in code.
//
// Frames: the world frame IS the robot base frame (x forward, y left, z up; the table top
// is z = 0). The hand's TCP ("grasp centre") sits in front of the palm between the finger
// roots; its frame: z along the straight fingers, x the palm normal (fingers curl toward
// +x), y across the fingers (index side +y).
#pragma once
#include <array>
#include <string>

#include <Eigen/Core>

#include "data_formats/episode.h"

namespace dq::sim {

inline constexpr int kArmDof = 7;
using episode::kHandDof;  // the hand of every episode

// Joint names in the model, base to flange.
inline constexpr std::array<const char*, kArmDof> kArmJointNames = {
    "arm_j1", "arm_j2", "arm_j3", "arm_j4", "arm_j5", "arm_j6", "arm_j7"};
// Actuated hand joints, in the ROHand's order: thumb flexion, index, middle, ring, little,
// thumb rotation. Each finger's distal phalanx follows its proximal one through an
// equality constraint (the ROHand's linkage).
inline constexpr std::array<const char*, kHandDof> kHandJointNames = {
    "thumb_flex", "index_prox", "middle_prox", "ring_prox", "little_prox", "thumb_rot"};

struct JointRange {
  double lo, hi;
};
// Rizon 4 joint limits (rad), from the vendor's data sheet.
const std::array<JointRange, kArmDof>& arm_joint_limits();
// Joint velocity limits used by the controller (rad/s).
const std::array<double, kArmDof>& arm_velocity_limits();
// ROHand joint ranges, open -> fully bent (rad), kHandJointNames order: the nominal ranges of
// dq::episode::rohand_default_ranges().
const std::array<JointRange, kHandDof>& hand_joint_ranges();
// A comfortable posture with the hand pointing down over the table.
const std::array<double, kArmDof>& arm_home();

// Link lengths (m): base to shoulder, upper arm, forearm, wrist to flange.
struct ArmGeometry {
  double shoulder_height = 0.365, upper = 0.36, fore = 0.34, flange = 0.08;
};

// MJCF pieces. robot_body_xml() is the arm + hand body tree (to go inside <worldbody>);
// robot_extra_xml() the <equality>, <actuator> and <sensor> sections' contents, returned as
// a pair of strings {equality, actuator}.
std::string robot_body_xml(bool wrist_camera);
std::string robot_equality_xml();
std::string robot_actuator_xml();
std::string robot_default_xml();  // <default> classes used by the robot
std::string robot_asset_xml();    // materials

// The hand's kinematics, from the same geometry robot_body_xml() builds (a test checks it against
// MuJoCo's sites): for joint angles q (rad, kHandJointNames order), each digit's root — the thumb's
// rotation joint, a finger's proximal joint — and tip, in the hand frame (the TCP's axes: x the palm
// normal, y towards the index, z along the straight fingers; origin at the hand mount). Digits in
// the order thumb, index, middle, ring, little. The distal joints follow their couplings.
// `distal`: each digit's distal joint; `thumb_flex`: the thumb's flexion joint (between its root
// and its distal joint).
struct HandKeypoints {
  std::array<Eigen::Vector3d, 5> root, distal, tip;
  Eigen::Vector3d thumb_flex;
};
HandKeypoints hand_keypoints(const std::array<double, kHandDof>& q);
// Each digit's length along its links, root to tip (m), same order.
std::array<double, 5> hand_digit_lengths();

// The TCP in the hand frame (HandKeypoints' frame): between the fingers, 0.135 m along them.
Eigen::Vector3d tcp_in_hand();

// Name of the TCP site and of the wrist camera.
inline constexpr const char* kTcpSite = "tcp";
inline constexpr const char* kWristCamera = "wrist";

}  // namespace dq::sim
