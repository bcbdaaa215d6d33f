// Writes a small dataset with the C++ writer, and expected.json with the values a reader
// must find, for the Python reader test (python_reader_test.py).
// Usage: episode_fixture <out dir>
#include <cstdio>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "data_formats/episode.h"
#include "data_formats/internal/record.h"
#include "data_formats/npy.h"
#include "tests/testing/episodes.h"

namespace stdfs = std::filesystem;
using nlohmann::json;

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  stdfs::path out = argv[1];
  dq::fs::make_dirs(out);
  auto a = dq::testing::write_synthetic_episode(out / "ep_000000", 6, 2, 11, "success");
  auto b = dq::testing::write_synthetic_episode(out / "ep_000001", 5, 2, 12, "failure");
  // Corrupt record 2 of the second episode: a reader must skip it by its CRC.
  size_t R = dq::episode::internal::RecordLayout::for_episode(7, 2).size;
  std::string bytes = dq::fs::read_file(out / "ep_000001" / "lowdim.bin");
  bytes[2 * R + 30] ^= 0x01;
  dq::fs::atomic_write(out / "ep_000001" / "lowdim.bin", bytes, false);
  b.erase(b.begin() + 2);

  json expected;
  for (auto [name, frames] : {std::pair{"ep_000000", &a}, std::pair{"ep_000001", &b}}) {
    json ep;
    for (const auto& f : *frames) {
      ep["seq"].push_back(f.seq);
      ep["t"].push_back(f.t);
      ep["tcp"].push_back(f.tcp);
      ep["joints"].push_back(f.joints);
      ep["hand"].push_back(f.hand);
      ep["action_hand"].push_back(f.action_hand);
      ep["clutch"].push_back(f.clutch);
      ep["buttons"].push_back(f.buttons);
      ep["image_age_ms_cam0"].push_back(f.image_age_ms[0]);  // camera 1's is NaN (not measured)
    }
    expected["episodes"][name] = ep;
  }
  // Pixels of frame 4 of ep_000000, camera 1: color (B,G,R as OpenCV holds it) and depth at (x=5, y=3).
  auto meta = dq::testing::synthetic_meta(2);
  auto imgs = dq::testing::synthetic_images(4, meta, 11);
  auto bgr = imgs[1].color.at<cv::Vec3b>(3, 5);
  expected["pixel"] = {{"episode", "ep_000000"}, {"frame", 4}, {"camera", "cam1"}, {"x", 5}, {"y", 3},
                       {"rgb", {bgr[2], bgr[1], bgr[0]}}, {"depth", imgs[1].depth.at<uint16_t>(3, 5)},
                       {"width", 32}, {"height", 24}};
  expected["K"] = meta.cameras[1].K;
  expected["base_T_cam"] = meta.cameras[1].base_T_cam;
  // An .npz as `dq data export` writes it.
  dq::npy::save_npz((out / "bundle.npz").string(),
                    {{"hand", dq::npy::from_doubles({0.5, 1.0, 1.5, 2.0, 2.5, 3.0}, {1, 6})},
                     {"episode", dq::npy::from_int32({0}, {1})}});
  dq::fs::atomic_write(out / "expected.json", expected.dump(1), false);
  return 0;
}
