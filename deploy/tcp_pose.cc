#include "deploy/tcp_pose.h"

#include "core/geometry.h"

namespace dq::deploy {

std::array<double, 7> to_array(const TcpPose& t) {
  const auto q = geom::matrix_to_quat(t.R);
  return {t.p.x(), t.p.y(), t.p.z(), q[0], q[1], q[2], q[3]};
}

TcpPose tcp_from_array(const std::array<double, 7>& a) {
  TcpPose t;
  t.p = {a[0], a[1], a[2]};
  t.R = geom::quat_to_matrix({a[3], a[4], a[5], a[6]});
  return t;
}

}  // namespace dq::deploy
