#include "deploy/action_source.h"

#include <algorithm>

#include <fmt/format.h>

#include "core/error.h"
#include "core/geometry.h"

namespace dq::deploy {

RecordedActions::RecordedActions(const episode::Episode& ep, int horizon) : horizon_(horizon) {
  if (horizon < 1) throw UsageError(fmt::format("recorded actions: horizon must be >= 1, got {}", horizon));
  if (ep.num_frames() < 1) throw Error(ep.dir().string(), "episode has no frames");
  steps_.reserve(static_cast<size_t>(ep.num_frames()) * 15);
  for (int64_t i = 0; i < ep.num_frames(); ++i) {
    const auto& f = ep.frame(i);
    const auto& a = f.action_tcp;
    const auto r6 = geom::matrix_to_6d(geom::quat_to_matrix({a[3], a[4], a[5], a[6]}));
    steps_.insert(steps_.end(), {a[0], a[1], a[2]});
    steps_.insert(steps_.end(), r6.begin(), r6.end());
    steps_.insert(steps_.end(), f.action_hand.begin(), f.action_hand.end());
  }
}

void RecordedActions::reserve_observation(const std::vector<episode::CameraInfo>&, ObservationBuffers* b) const {
  b->max_points = 1;
  b->cloud.coords.assign(3, 0);
  b->cloud.feats.assign(6, 0.0f);
}

void RecordedActions::build_observation(const std::vector<episode::CameraFrame>&, const std::vector<episode::CameraInfo>&,
                                        ObservationBuffers*, StageTimes* times) const {
  if (times) *times = StageTimes{};
}

void RecordedActions::predict_chunk(const policy::Cloud&, int64_t tick, Rng&, DecodedChunk* out, StageTimes* times) {
  out->horizon = horizon_;
  out->values.resize(static_cast<size_t>(horizon_) * 15);
  const int64_t last = num_frames() - 1;
  for (int h = 0; h < horizon_; ++h) {
    const int64_t k = std::clamp<int64_t>(tick + h, 0, last);
    std::copy_n(steps_.begin() + k * 15, 15, out->values.begin() + static_cast<int64_t>(h) * 15);
  }
  if (times) times->inference_ms = 0;
}

void RecordedActions::to_command(const double* v, TcpPose* tcp, std::array<double, 6>* hand, int* code) const {
  tcp->p = {v[0], v[1], v[2]};
  tcp->R = geom::sixd_to_matrix(v + 3);
  for (int j = 0; j < 6; ++j) (*hand)[j] = v[9 + j];
  *code = -1;
}

}  // namespace dq::deploy
