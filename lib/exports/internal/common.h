// dq/exports internals shared by the exporters.
#pragma once
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data_formats/episode.h"

namespace dq::exports::internal {

// The output folder is built as <out>.partial and renamed to <out> when complete, so an
// interrupted export never looks finished. Refuses an `out` that exists and is not empty.
class StagedDir {
 public:
  explicit StagedDir(const std::filesystem::path& out);
  ~StagedDir();  // removes the partial folder unless commit() ran
  const std::filesystem::path& path() const { return tmp_; }
  void commit();

 private:
  std::filesystem::path out_, tmp_;
  bool done_ = false;
};

// Episodes opened in order; all must have the same arm_dof (and, when `same_cameras`, the same
// camera names and sizes). Throws dq::Error naming the episode that differs.
std::vector<episode::Episode> open_episodes(const std::vector<std::filesystem::path>& dirs, bool same_cameras);

// Camera parameters as JSON (name, size, K, distortion, depth_scale, base_T_cam 4x4 rows).
nlohmann::json camera_json(const episode::CameraInfo& c);

// Appends v's bytes (little-endian on x86) to a byte string.
template <class T>
void put(std::string& s, const T& v) {
  s.append(reinterpret_cast<const char*>(&v), sizeof(T));
}

// Colour image (BGR in dq) as tightly packed RGB rows.
std::string rgb_bytes(const cv::Mat& bgr);

}  // namespace dq::exports::internal
