// deploy: what the control loop asks of a policy (deploy/control_loop.h), so that a trained run
// (PolicyRunner) and a recorded demonstration's own actions (RecordedActions: the oracle that
// separates learning failures from distortion in the control loop) run through the same loop.
//
// A source turns the tick's camera frames into its observation (build_observation; no
// allocation once reserve_observation() sized the buffers), the observation of tick t into a
// chunk of `horizon` steps (predict_chunk; step h is meant for tick t + h), and one ensembled
// step of a chunk into the command (to_command; no allocation).
// Threads: predict_chunk() may run on the inference thread while build_observation() and
// to_command() run on the control thread; never two predict_chunk() at once.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

#include "core/rng.h"
#include "deploy/tcp_pose.h"
#include "data_formats/episode.h"
#include "perception/cloud.h"
#include "perception/voxel.h"
#include "policy/policy.h"

namespace dq::deploy {

struct DecodedChunk {
  int horizon = 0;
  // Per step: the vector that is ensembled — xyz (3), 6-D rotation (6), then the hand part:
  // 6 joints (raw, separate), 1 continuous code (code) or K class probabilities (classify).
  std::vector<double> values;  // horizon x ensemble_dim, row-major
};

struct StageTimes {
  double cloud_ms = 0, inference_ms = 0;
  int64_t points = 0, voxels = 0;
};

// The control loop's observation buffers: camera frames -> merged cloud -> voxels -> the
// policy's input. PolicyRunner::reserve_observation() sizes them for the worst case (every
// pixel a point, every point a voxel); build_observation() then never allocates.
struct ObservationBuffers {
  std::vector<int> cameras;  // indices of the run's cameras in the backend's list
  perception::CloudBuffer points;
  perception::VoxelScratch scratch;
  perception::VoxelArrays voxels;
  policy::Cloud cloud;       // the policy's input (coords, xyz + ImageNet-normalised rgb)
  int64_t max_points = 0;
};

class ActionSource {
 public:
  virtual ~ActionSource() = default;
  virtual int horizon() const = 0;
  virtual int ensemble_dim() const = 0;
  virtual void reserve_observation(const std::vector<episode::CameraInfo>& infos, ObservationBuffers* b) const = 0;
  virtual void build_observation(const std::vector<episode::CameraFrame>& frames,
                                 const std::vector<episode::CameraInfo>& infos, ObservationBuffers* b,
                                 StageTimes* times = nullptr) const = 0;
  // The chunk for the observation of control tick `tick` into *out (its storage reused).
  virtual void predict_chunk(const policy::Cloud& cloud, int64_t tick, Rng& rng, DecodedChunk* out,
                             StageTimes* times) = 0;
  // One ensembled step -> TCP pose (base frame) and hand joints (rad); *code is the executed
  // hand code (-1 when the source sends joints).
  virtual void to_command(const double* v, TcpPose* tcp, std::array<double, 6>* hand, int* code) const = 0;
};

// A demonstration's recorded commands as a source: the chunk for tick t is the episode's
// action_tcp / action_hand of frames t, t+1, ... (the last frame repeated past the end); the
// observation is not used. Layout per step: xyz, 6-D rotation, 6 hand joints.
class RecordedActions : public ActionSource {
 public:
  RecordedActions(const episode::Episode& ep, int horizon);
  int horizon() const override { return horizon_; }
  int ensemble_dim() const override { return 15; }
  int64_t num_frames() const { return static_cast<int64_t>(steps_.size() / 15); }
  void reserve_observation(const std::vector<episode::CameraInfo>&, ObservationBuffers* b) const override;
  void build_observation(const std::vector<episode::CameraFrame>&, const std::vector<episode::CameraInfo>&,
                         ObservationBuffers* b, StageTimes* times) const override;
  void predict_chunk(const policy::Cloud&, int64_t tick, Rng&, DecodedChunk* out, StageTimes* times) override;
  void to_command(const double* v, TcpPose* tcp, std::array<double, 6>* hand, int* code) const override;

 private:
  int horizon_;
  std::vector<double> steps_;  // frames x 15
};

}  // namespace dq::deploy
