// Fuzzes the WebXR message parser (lib/hw/xr_teleop.cc: parse_xr_message) and what its frames
// drive: each input line is one message; accepted frames go to two XrTeleop (the default base
// rotation and an oblique one) ticking at 50 Hz, and their hand-tracking joints to the
// HandRetargeter. Properties: the arm target stays finite, inside the workspace box, with a
// rotation matrix; retargeted hand joints are finite.
#include "hw/xr_teleop.h"

#include <cmath>
#include <sstream>

#include <Eigen/Geometry>

#include "core/error.h"
#include "hw/hand_retarget.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

void check_target(const dq::hw::XrTeleop& t, const dq::hw::XrTeleopConfig& cfg) {
  const Eigen::Vector3d& p = t.target_position();
  const Eigen::Matrix3d& R = t.target_rotation();
  DQ_FUZZ_CHECK(p.allFinite() && R.allFinite());
  for (int k = 0; k < 3; ++k) DQ_FUZZ_CHECK(p[k] >= cfg.box_min[k] - 1e-9 && p[k] <= cfg.box_max[k] + 1e-9);
  DQ_FUZZ_CHECK((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-6);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  dq::hw::XrTeleopConfig straight, oblique;
  oblique.base_R_xr = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix() * straight.base_R_xr;
  const Eigen::Vector3d p0(0.5, 0.0, 0.3);
  const Eigen::Matrix3d R0 = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  dq::hw::XrTeleop a(straight, p0, R0), b(oblique, p0, R0);
  dq::hw::HandRetargeter hand;
  std::istringstream lines(dq::fuzz::bytes(data, size));
  std::string line;
  double now = 0;
  for (int n = 0; n < 64 && std::getline(lines, line); ++n) {
    now += 0.02;
    try {
      const dq::hw::XrFrame f = dq::hw::parse_xr_message(line);
      a.on_frame(f, now);
      b.on_frame(f, now);
      if (f.hand) {
        try {
          const dq::hw::RetargetResult r = hand.retarget(*f.hand);
          for (double q : r.q) DQ_FUZZ_CHECK(std::isfinite(q));
        } catch (const dq::Error&) {
        }
      }
    } catch (const dq::Error&) {
    }
    a.update(now, 0.02);
    b.update(now, 0.02);
    check_target(a, straight);
    check_target(b, oblique);
  }
  return 0;
}
