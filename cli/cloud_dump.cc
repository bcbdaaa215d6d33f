#include "cli/cloud_dump.h"

#include <fmt/format.h>

#include "core/fs.h"
#include "exports/ply.h"
#include "policy/codec.h"

namespace dq::cli {

CloudDumper::CloudDumper(const std::filesystem::path& dir, const perception::Box& workspace, const std::string& what)
    : dir_(dir) {
  fs::make_dirs(dir_);
  exports::write_box_ply(dir_ / "workspace_box.ply", workspace, "workspace crop box (base frame, m)");
  index_ = {{"what", what},
            {"frame", "robot base (m)"},
            {"workspace", {{"min", {workspace.min[0], workspace.min[1], workspace.min[2]}},
                           {"max", {workspace.max[0], workspace.max[1], workspace.max[2]}}}},
            {"box", "workspace_box.ply"},
            {"clouds", nlohmann::json::array()}};
  write_index();
}

void CloudDumper::dump(const policy::Cloud& cloud, const std::string& name, nlohmann::json extra) {
  const int64_t n = cloud.size();
  xyz_.resize(3 * static_cast<size_t>(n));
  rgb_.resize(3 * static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    const float* f = cloud.feats.data() + policy::kFeatureDim * i;
    for (int k = 0; k < 3; ++k) {
      xyz_[3 * i + k] = f[k];
      rgb_[3 * i + k] = f[3 + k] * policy::kImageNetStd[k] + policy::kImageNetMean[k];
    }
  }
  const std::string file = name + ".ply";
  exports::write_ply(dir_ / file, xyz_.data(), rgb_.data(), n, index_["what"].get<std::string>() + ": " + name);
  if (!extra.is_object()) extra = nlohmann::json::object();
  extra["file"] = file;
  extra["points"] = n;
  index_["clouds"].push_back(extra);
  write_index();
}

void CloudDumper::write_index() const { fs::atomic_write(dir_ / "clouds.json", index_.dump(1) + "\n", false); }

void CloudDumpSource::predict_chunk(const policy::Cloud& cloud, int64_t tick, Rng& rng, deploy::DecodedChunk* out,
                                    deploy::StageTimes* times) {
  dump_.dump(cloud, fmt::format("obs_{:05d}", tick), {{"tick", tick}});
  in_.predict_chunk(cloud, tick, rng, out, times);
}

}  // namespace dq::cli
