#include "tests/testing/episodes.h"

#include <cmath>

#include <fmt/format.h>

#include "core/rng.h"

namespace dq::testing {

episode::Meta synthetic_meta(int cams, int w, int h, const std::string& task) {
  episode::Meta m;
  m.task = task;
  m.operator_name = "test";
  m.source = "sim";
  m.control_rate_hz = 10;
  m.start_time_unix = 1.7e9;
  for (int c = 0; c < cams; ++c) {
    episode::CameraInfo ci;
    ci.name = fmt::format("cam{}", c);
    ci.serial = fmt::format("test-{}", c);
    ci.model = "synthetic";
    ci.width = w;
    ci.height = h;
    ci.K = {w * 1.2, 0, w / 2.0, 0, w * 1.2, h / 2.0, 0, 0, 1};
    ci.base_T_cam = {1, 0, 0, 0.1 * c, 0, 1, 0, 0, 0, 0, 1, 0.5, 0, 0, 0, 1};
    m.cameras.push_back(ci);
  }
  return m;
}

episode::Frame synthetic_frame(int64_t i, uint64_t seed, int arm_dof) {
  Rng rng(seed * 1000003 + static_cast<uint64_t>(i));
  episode::Frame f;
  f.t = 0.1 * i + 0.001 * rng.uniform();
  for (int k = 0; k < 3; ++k) f.tcp[k] = rng.uniform(-0.5, 0.5);
  double a = rng.uniform(0, M_PI);
  f.tcp[3] = std::cos(a / 2);
  f.tcp[4] = std::sin(a / 2);
  f.tcp[5] = f.tcp[6] = 0;
  f.joints.resize(arm_dof);
  for (auto& j : f.joints) j = rng.uniform(-2, 2);
  for (auto& h : f.hand) h = rng.uniform(0, 1.5);
  f.action_tcp = f.tcp;
  f.action_tcp[0] += 0.01;
  for (int k = 0; k < 6; ++k) f.action_hand[k] = f.hand[k] + 0.05;
  f.clutch = static_cast<uint8_t>(i % 7 != 3);
  f.buttons = static_cast<uint32_t>(i % 4);
  f.image_age_ms[0] = static_cast<float>(12.5 + i);  // camera 1 left unmeasured (NaN)
  return f;
}

std::vector<episode::CameraFrame> synthetic_images(int64_t i, const episode::Meta& m, uint64_t seed) {
  std::vector<episode::CameraFrame> out;
  for (size_t c = 0; c < m.cameras.size(); ++c) {
    const auto& ci = m.cameras[c];
    episode::CameraFrame cf;
    cf.color.create(ci.height, ci.width, CV_8UC3);
    cf.depth.create(ci.height, ci.width, CV_16UC1);
    for (int y = 0; y < ci.height; ++y)
      for (int x = 0; x < ci.width; ++x) {
        cf.color.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uint8_t>(x * 7 + i), static_cast<uint8_t>(y * 5 + c),
                                                 static_cast<uint8_t>((x + y + seed) & 0xff));
        cf.depth.at<uint16_t>(y, x) = static_cast<uint16_t>(500 + x * 3 + y * 11 + i + 100 * c);
      }
    out.push_back(cf);
  }
  return out;
}

std::vector<episode::Frame> write_synthetic_episode(const std::filesystem::path& dir, int64_t n, int cams, uint64_t seed,
                                                    const std::string& outcome, const std::string& task) {
  auto meta = synthetic_meta(cams, 32, 24, task);
  episode::Writer w(dir, meta);
  std::vector<episode::Frame> frames;
  for (int64_t i = 0; i < n; ++i) {
    auto f = synthetic_frame(i, seed);
    w.append(f, synthetic_images(i, meta, seed));
    f.seq = i;
    f.cam_mask = (1u << cams) - 1;
    frames.push_back(f);
  }
  episode::Annotations a;
  a.outcome = outcome;
  if (n > 0) a.phases = {{"grasp", true, n / 2}, {"place", outcome == "success", outcome == "success" ? n - 1 : -1}};
  w.close(a);
  return frames;
}

}  // namespace dq::testing
