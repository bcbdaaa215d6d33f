// dq/policy: the training randomness of a batch, drawn per sample.
//
// Dropout masks, diffusion noise and diffusion timesteps for sample b come from streams keyed
// by that sample's seed and by the order of the calls in the forward pass (call k of the pass
// uses stream k of every sample), and each sample's draws cover only its own rows. So what a
// sample draws does not depend on which other samples share its batch, how many tokens they
// pad it to, or how many processes the batch is split across: under `mpirun dq train` every
// rank draws, for its part of the batch, exactly what one process with the whole batch would.
#pragma once
#include <cstdint>
#include <vector>

#include "core/rng.h"
#include "tensor/tensor.h"

namespace dq::policy {

class SampleStreams {
 public:
  explicit SampleStreams(std::vector<uint64_t> seeds) : seeds_(std::move(seeds)) {}
  int64_t size() const { return static_cast<int64_t>(seeds_.size()); }
  // Starts the next call; its streams are stream(b, call) for every sample b.
  uint64_t begin_call() { return calls_++; }
  Rng stream(int64_t b, uint64_t call) const { return Rng(seeds_[static_cast<size_t>(b)], call + 1); }
  // Inverted-dropout mask for a [B, ...] tensor (B = size()): each element 1/(1-p) with
  // probability 1-p, else 0; row b drawn from sample b's stream in row-major order, so padding
  // at the end of a sample's rows does not change the draws of its real rows.
  Tensor dropout_mask(const Shape& s, double p);

 private:
  std::vector<uint64_t> seeds_;
  uint64_t calls_ = 0;
};

}  // namespace dq::policy
