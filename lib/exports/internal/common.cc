#include "exports/internal/common.h"

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/fs.h"

namespace dq::exports::internal {

namespace stdfs = std::filesystem;

StagedDir::StagedDir(const stdfs::path& out) : out_(out), tmp_(out.string() + ".partial") {
  if (stdfs::exists(out_) && !(stdfs::is_directory(out_) && stdfs::is_empty(out_)))
    throw Error(out_.string(), "exists and is not an empty folder (choose another output)");
  std::error_code ec;
  stdfs::remove_all(tmp_, ec);  // a partial export of an earlier, interrupted run
  fs::make_dirs(tmp_);
}

StagedDir::~StagedDir() {
  if (done_) return;
  std::error_code ec;
  stdfs::remove_all(tmp_, ec);
}

void StagedDir::commit() {
  std::error_code ec;
  if (stdfs::exists(out_)) stdfs::remove(out_, ec);  // the empty folder
  stdfs::rename(tmp_, out_, ec);
  if (ec) throw Error(out_.string(), "could not move the export into place: " + ec.message());
  done_ = true;
}

std::vector<episode::Episode> open_episodes(const std::vector<stdfs::path>& dirs, bool same_cameras) {
  std::vector<episode::Episode> eps;
  for (const auto& d : dirs) {
    eps.push_back(episode::Episode::open(d));
    const auto& a = eps.front().meta();
    const auto& b = eps.back().meta();
    if (b.arm_dof != a.arm_dof)
      throw Error(d.string(), fmt::format("arm_dof {} differs from the first episode's ({})", b.arm_dof, a.arm_dof));
    if (!same_cameras) continue;
    bool same = a.cameras.size() == b.cameras.size();
    for (size_t c = 0; same && c < a.cameras.size(); ++c)
      same = a.cameras[c].name == b.cameras[c].name && a.cameras[c].width == b.cameras[c].width &&
             a.cameras[c].height == b.cameras[c].height;
    if (!same) throw Error(d.string(), "cameras (names or sizes) differ from the first episode's; export them separately");
  }
  if (eps.empty()) throw Error("no episodes to export");
  return eps;
}

nlohmann::json camera_json(const episode::CameraInfo& c) {
  nlohmann::json T = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) T.push_back({c.base_T_cam[4 * r], c.base_T_cam[4 * r + 1], c.base_T_cam[4 * r + 2], c.base_T_cam[4 * r + 3]});
  return {{"name", c.name},
          {"width", c.width},
          {"height", c.height},
          {"K", {{c.K[0], c.K[1], c.K[2]}, {c.K[3], c.K[4], c.K[5]}, {c.K[6], c.K[7], c.K[8]}}},
          {"distortion", c.distortion},
          {"depth_scale", c.depth_scale},
          {"base_T_cam", T},
          {"model", c.model},
          {"serial", c.serial}};
}

std::string rgb_bytes(const cv::Mat& bgr) {
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  if (!rgb.isContinuous()) rgb = rgb.clone();
  return std::string(reinterpret_cast<const char*>(rgb.data), rgb.total() * rgb.elemSize());
}

}  // namespace dq::exports::internal
