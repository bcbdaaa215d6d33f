// deploy: a trained run (dq train's folder) as the control loop uses it: camera frames in,
// a chunk of decoded actions out — absolute TCP poses in the base frame and hand joint targets.
//
// Hand decoding per scheme: code — the continuous code is kept for ensembling and only at
// execution rounded to the nearest code, whose hand state is sent (the paper's run-time
// projection); classify — the class probabilities are kept, the argmax code's state is sent;
// raw / separate — the joints, un-normalised. A policy trained on a gripper dataset (policy.json
// hand_dim 1) predicts the gripper's width (m) as its one hand value: replay scores it, but no
// backend here drives a gripper (predicts_hand_joints() is false; dq deploy / eval refuse it).
#pragma once
#include <array>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/rng.h"
#include "data_formats/episode.h"
#include "deploy/action_source.h"
#include "perception/cache.h"
#include "policy/codec.h"
#include "policy/policy.h"
#include "quant/reindex.h"

namespace dq::deploy {

// The run-time settings a run recommends (lib/policy/codec.h).
using DeployDefaults = policy::DeploySettings;

class PolicyRunner : public ActionSource {
 public:
  // Loads <run>/run.json (its seal, run_sha256, required and checked: core/run_seal.h),
  // <run>/policy.safetensors (checked against run.json's weights_sha256, required) and, for
  // code/classify, the run's copy of the quantizer's codebook. `run` may also be a checkpoint
  // folder of a run (checkpoints/epoch_N, which has its own run.json). Throws dq::Error naming
  // the file on a missing, unsealed, changed, damaged or non-finite part.
  explicit PolicyRunner(const std::string& run_dir);
  const policy::PolicyConfig& config() const { return policy_->config(); }
  policy::HandScheme scheme() const { return policy_->config().hand; }
  int horizon() const override { return policy_->config().horizon; }
  int ensemble_dim() const override { return ensemble_dim_; }
  const perception::CloudConfig& cloud_config() const { return cloud_; }
  const policy::Normalization& normalization() const { return norm_; }
  // Hand values a raw / separate policy predicts (config().hand_dim: 6 joints, or 1 for a
  // gripper's width); code / classify send a codebook state of policy::kHandDim joints.
  int hand_dim() const { return policy::uses_codes(scheme()) ? policy::kHandDim : config().hand_dim; }
  // True when the commands drive the 6-joint hand (false for a gripper policy).
  bool predicts_hand_joints() const { return hand_dim() == policy::kHandDim; }
  // The cameras of the training data (run.json "cameras": names, resolution, intrinsics,
  // extrinsics of the first training episode); empty for runs that predate the record.
  const std::vector<episode::CameraInfo>& trained_cameras() const { return cameras_; }
  // DDIM steps per prediction: the run's deploy.inference_steps, else the trained config's
  // value, unless set (1 .. train timesteps; 0 restores the run's). Fewer steps are faster and coarser; throws dq::UsageError when out of range.
  void set_inference_steps(int n);
  int inference_steps() const;
  // The run's recommended run-time settings (defaults for runs that predate the record). The
  // runner already uses deploy_defaults().inference_steps unless set_inference_steps() is called.
  const DeployDefaults& deploy_defaults() const { return deploy_; }
  // SHA-256 of the run's quantizer re-index (reindex.json; code / classify, else empty): hand
  // code labels written by dq reindex record the same hash when they come from this quantizer.
  const std::string& reindex_sha256() const { return reindex_sha256_; }
  // What the run learnt to predict (run.json action_source, policy/codec.h's action target; runs
  // without it: the commands), from the sealed run.json this runner loaded.
  policy::ActionTarget action_target() const { return action_target_; }

  // Observation -> chunk. frames/infos as a backend delivers them.
  void predict(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
               Rng& rng, DecodedChunk* out, StageTimes* times = nullptr);

  // The same in two halves, for the control loop. build_observation() (camera frames -> the
  // policy's input cloud) allocates nothing once reserve_observation() sized the buffers for
  // these cameras; predict_cloud() runs the network (which allocates: the control loop runs
  // it on a dedicated thread in async mode) and decodes into *out, whose storage is reused.
  // predict() is exactly reserve_observation() + build_observation() + predict_cloud(). Threads: predict_cloud()
  // may run on one thread (the inference thread) while build_observation() and to_command()
  // run on another — those only read the run's configuration; never two predict_cloud() at once.
  void reserve_observation(const std::vector<episode::CameraInfo>& infos, ObservationBuffers* b) const override;
  void build_observation(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
                         ObservationBuffers* b, StageTimes* times = nullptr) const override;
  void predict_cloud(const policy::Cloud& cloud, Rng& rng, DecodedChunk* out, StageTimes* times = nullptr);
  // ActionSource: predict_cloud (the network does not need the tick).
  void predict_chunk(const policy::Cloud& cloud, int64_t, Rng& rng, DecodedChunk* out, StageTimes* times) override {
    predict_cloud(cloud, rng, out, times);
  }
  // Splits one ensembled vector into the command: TCP pose (x y z qw qx qy qz) and hand (rad;
  // a gripper policy: hand[0] is the width in metres, the rest 0); *code gets the executed code
  // index (code / classify; -1 otherwise).
  void to_command(const double* v, TcpPose* tcp, std::array<double, 6>* hand, int* code) const override;
  // The network's output (normalised, policy/codec.h) -> the chunk's ensembled values
  // (predict_cloud's last step).
  void decode(const policy::Prediction& p, DecodedChunk* out) const;

 private:
  std::unique_ptr<policy::Policy> policy_;
  policy::Normalization norm_;
  perception::CloudConfig cloud_;
  std::unique_ptr<quant::HandCodebook> codebook_;
  std::vector<episode::CameraInfo> cameras_;
  DeployDefaults deploy_;
  std::string reindex_sha256_;
  policy::ActionTarget action_target_ = policy::ActionTarget::kCommand;
  int ensemble_dim_ = policy::kArmDim;
};

}  // namespace dq::deploy
