// deploy: a commanded TCP pose, base frame — position in metres and rotation matrix — as the
// action sources decode it and the safety filter limits it. The backend's wire format (x y z
// qw qx qy qz) is made only where the pose leaves the loop (to_array).
#pragma once
#include <array>

#include <Eigen/Core>

namespace dq::deploy {

struct TcpPose {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
};

// x y z qw qx qy qz (hw::Backend, episode frames) <-> TcpPose.
std::array<double, 7> to_array(const TcpPose& t);
TcpPose tcp_from_array(const std::array<double, 7>& a);

}  // namespace dq::deploy
