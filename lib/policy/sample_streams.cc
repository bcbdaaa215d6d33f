#include "policy/sample_streams.h"

#include <fmt/format.h>

#include "core/error.h"

namespace dq::policy {

Tensor SampleStreams::dropout_mask(const Shape& s, double p) {
  if (s.dim() < 1 || s[0] != size())
    throw Error(fmt::format("dropout: tensor {} does not have the batch's {} samples in dim 0", s.str(), size()));
  if (p < 0 || p >= 1) throw Error(fmt::format("dropout: p = {} not in [0, 1)", p));
  const uint64_t call = begin_call();
  Tensor mask(s);
  const int64_t per = s.numel() / s[0];
  const float keep = static_cast<float>(1.0 / (1.0 - p));
  for (int64_t b = 0; b < s[0]; ++b) {
    Rng r = stream(b, call);
    float* m = mask.data() + b * per;
    for (int64_t i = 0; i < per; ++i) m[i] = r.uniform() >= p ? keep : 0.0f;
  }
  return mask;
}

}  // namespace dq::policy
