#include "deploy/camera_check.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Core>
#include <fmt/format.h>

#include "core/geometry.h"

namespace dq::deploy {

Resolution camera_resolution(const std::vector<episode::CameraInfo>& trained, int width, int height) {
  Resolution r;
  if (!trained.empty() && trained[0].width > 0 && trained[0].height > 0) {
    r.width = trained[0].width;
    r.height = trained[0].height;
    r.trained = true;
  }
  if (width > 0 || height > 0) r.trained = false;
  if (width > 0) r.width = width;
  if (height > 0) r.height = height;
  return r;
}

namespace {

Eigen::Matrix4d to_matrix(const std::array<double, 16>& a) {
  Eigen::Matrix4d m;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) m(i, j) = a[static_cast<size_t>(4 * i + j)];
  return m;
}

std::string describe(const episode::CameraInfo& tr, const episode::CameraInfo& live) {
  std::vector<std::string> what;
  if (tr.width != live.width || tr.height != live.height)
    what.push_back(fmt::format("resolution {}x{} (trained {}x{})", live.width, live.height, tr.width, tr.height));
  bool k_differs = false;
  for (size_t i = 0; i < 9; ++i) {
    const double a = tr.K[i], b = live.K[i];
    if (std::abs(a - b) > 1e-6 * std::max(std::abs(a), std::abs(b))) k_differs = true;
  }
  if (k_differs)
    what.push_back(fmt::format("intrinsics K (fx {:.2f} fy {:.2f} cx {:.2f} cy {:.2f}; trained {:.2f} {:.2f} {:.2f} {:.2f})",
                               live.K[0], live.K[4], live.K[2], live.K[5], tr.K[0], tr.K[4], tr.K[2], tr.K[5]));
  const Eigen::Matrix4d A = to_matrix(tr.base_T_cam), B = to_matrix(live.base_T_cam);
  const double dt = (A.block<3, 1>(0, 3) - B.block<3, 1>(0, 3)).norm();
  const double dr = geom::rotation_angle(A.block<3, 3>(0, 0), B.block<3, 3>(0, 0)) * 180.0 / M_PI;
  if (dt > 1e-3 || dr > 0.1) what.push_back(fmt::format("extrinsics base_T_cam ({:.1f} mm, {:.2f} deg from the trained pose)", 1e3 * dt, dr));
  std::string s;
  for (const auto& w : what) s += (s.empty() ? "" : ", ") + w;
  return s;
}

}  // namespace

std::vector<std::string> camera_differences(const std::vector<episode::CameraInfo>& trained,
                                            const std::vector<episode::CameraInfo>& live) {
  std::vector<std::string> out;
  if (trained.empty()) return out;
  for (const auto& tr : trained) {
    auto it = std::find_if(live.begin(), live.end(), [&](const episode::CameraInfo& c) { return c.name == tr.name; });
    if (it == live.end()) {
      out.push_back(tr.name + ": in the training data, not on this backend");
      continue;
    }
    std::string d = describe(tr, *it);
    if (!d.empty()) out.push_back(tr.name + ": " + d);
  }
  for (const auto& c : live)
    if (std::none_of(trained.begin(), trained.end(), [&](const episode::CameraInfo& t) { return t.name == c.name; }))
      out.push_back(c.name + ": not in the training data");
  return out;
}

std::string camera_warning(const std::vector<std::string>& differences, const std::string& ckpt) {
  if (differences.empty()) return "";
  std::string s = "the cameras differ from those policy " + ckpt + " was trained with: ";
  for (size_t i = 0; i < differences.size(); ++i) s += (i ? "; " : "") + differences[i];
  return s;
}

}  // namespace dq::deploy
