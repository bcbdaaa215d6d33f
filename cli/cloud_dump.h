// dq CLI: the clouds a policy sees, as PLY files to open in MeshLab, CloudCompare or pcl_viewer
// (`dq deploy --dump-clouds DIR`, `dq train --dump-clouds N`), so that deployment and training
// inputs can be compared. Each cloud is the policy's input: the cropped, voxelised points (voxel
// means) in the robot base frame with their colours; DIR/workspace_box.ply is the crop box and
// DIR/clouds.json lists the files with their point counts.
#pragma once
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "deploy/action_source.h"
#include "perception/cloud.h"
#include "policy/policy.h"

namespace dq::cli {

class CloudDumper {
 public:
  // Creates `dir` and writes its workspace_box.ply; `what` says whose clouds they are.
  CloudDumper(const std::filesystem::path& dir, const perception::Box& workspace, const std::string& what);
  // <dir>/<name>.ply from a policy input (xyz + ImageNet-normalised rgb per voxel); `extra` goes
  // into its clouds.json entry.
  void dump(const policy::Cloud& cloud, const std::string& name, nlohmann::json extra = {});
  // Writes clouds.json (also after each dump, so an interrupted run keeps its index).
  void write_index() const;
  int64_t count() const { return static_cast<int64_t>(index_["clouds"].size()); }
  const std::filesystem::path& dir() const { return dir_; }

 private:
  std::filesystem::path dir_;
  nlohmann::json index_;
  std::vector<float> xyz_, rgb_;
};

// A policy with every observation it predicts from (tick t: DIR/obs_<t>.ply) dumped; everything
// else forwarded. The file is written on the thread that runs the prediction.
class CloudDumpSource : public deploy::ActionSource {
 public:
  CloudDumpSource(deploy::ActionSource& inner, CloudDumper& dumper) : in_(inner), dump_(dumper) {}
  int horizon() const override { return in_.horizon(); }
  int ensemble_dim() const override { return in_.ensemble_dim(); }
  void reserve_observation(const std::vector<episode::CameraInfo>& infos, deploy::ObservationBuffers* b) const override {
    in_.reserve_observation(infos, b);
  }
  void build_observation(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
                         deploy::ObservationBuffers* b, deploy::StageTimes* times) const override {
    in_.build_observation(frames, infos, b, times);
  }
  void predict_chunk(const policy::Cloud& cloud, int64_t tick, Rng& rng, deploy::DecodedChunk* out,
                     deploy::StageTimes* times) override;
  void to_command(const double* v, deploy::TcpPose* tcp, std::array<double, 6>* hand, int* code) const override {
    in_.to_command(v, tcp, hand, code);
  }

 private:
  deploy::ActionSource& in_;
  CloudDumper& dump_;
};

}  // namespace dq::cli
