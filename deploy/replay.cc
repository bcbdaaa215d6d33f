// The offline replay evaluation (replay.h).
#include "deploy/replay.h"

#include <algorithm>
#include <cmath>

#include "core/fs.h"
#include "core/geometry.h"
#include "core/rng.h"
#include "data_formats/npy.h"
#include "deploy/tcp_pose.h"
#include "policy/codec.h"

namespace dq::deploy {

void ReplayStats::fill(nlohmann::json& j) const {
  j["actions_compared"] = n;
  j["tcp_position_error_mm"] = pos_mm();
  j["tcp_rotation_error_deg"] = rot_deg();
  if (n_hand) j["hand_joint_error_rad"] = hand_rad();
  if (n_grip) {
    j["gripper_error_mm"] = grip_mm();
    j["gripper_steps"] = n_grip;
  }
  if (n_code) {
    j["hand_code_accuracy"] = code_acc();
    j["hand_code_steps"] = n_code;
  }
}

// The hand target and code label are those of the target's frame for both action targets.
ReplayStats replay_episode(const episode::Episode& ep, int replan, uint64_t seed, PolicyRunner& runner,
                           const std::function<void()>& on_prediction) {
  ReplayStats s;
  s.episode = ep.dir().string();
  Rng rng(seed);
  const int H = runner.horizon();
  // Recorded hand codes (dq reindex labels), to score the executed code of code schemes.
  // Labels of another quantizer (another dq reindex) number other hand states: not scored.
  std::vector<double> labels;
  if (episode::has_derived(ep, "hand_index") && !runner.reindex_sha256().empty()) {
    std::string made_by;
    try {
      made_by = nlohmann::json::parse(fs::read_file(ep.dir() / "derived" / "hand_index.json"))
                    .value("provenance", nlohmann::json::object())
                    .value("reindex_sha256", "");
    } catch (const nlohmann::json::exception&) {
    }
    if (made_by == runner.reindex_sha256())
      labels = npy::to_doubles(npy::parse(episode::read_derived(ep, "hand_index"), "hand_index"), "hand_index");
    else
      s.other_labels = 1;
  }
  // A gripper policy's target: the episode's gripper action (derived/action_gripper, metres).
  std::vector<double> gripper;
  if (!runner.predicts_hand_joints() && episode::has_derived(ep, "action_gripper"))
    gripper = npy::to_doubles(npy::parse(episode::read_derived(ep, "action_gripper"), "action_gripper"), "action_gripper");
  for (int64_t i = 0; i < ep.num_frames(); i += replan) {
    std::vector<episode::CameraFrame> frames(ep.meta().cameras.size());
    for (size_t c = 0; c < frames.size(); ++c) frames[c] = ep.images(i, static_cast<int>(c));
    DecodedChunk chunk;
    runner.predict(frames, ep.meta().cameras, rng, &chunk);
    for (int h = 0; h < replan && h < H && i + h < ep.num_frames(); ++h) {
      const int64_t k = policy::action_target_frame(runner.action_target(), i, h, ep.num_frames());
      const auto& rec = ep.frame(k);
      const auto& target = policy::action_target_pose(runner.action_target(), rec);
      TcpPose tcp;
      std::array<double, 6> hand;
      int code;
      runner.to_command(&chunk.values[static_cast<size_t>(h) * runner.ensemble_dim()], &tcp, &hand, &code);
      const TcpPose want = tcp_from_array(target);
      s.pos += (tcp.p - want.p).norm();
      s.rot += geom::rotation_angle(tcp.R, want.R);
      if (runner.predicts_hand_joints()) {
        double he = 0;
        for (int j = 0; j < 6; ++j) he += std::abs(hand[j] - rec.action_hand[j]);
        s.hand += he / 6;
        ++s.n_hand;
      } else if (static_cast<size_t>(k) < gripper.size()) {
        s.grip += std::abs(hand[0] - gripper[static_cast<size_t>(k)]);
        ++s.n_grip;
      }
      ++s.n;
      if (code >= 0 && static_cast<size_t>(k) < labels.size()) {
        ++s.n_code;
        s.code_ok += static_cast<int>(labels[static_cast<size_t>(k)]) == code;
      }
    }
    if (on_prediction) on_prediction();
  }
  return s;
}

}  // namespace dq::deploy
