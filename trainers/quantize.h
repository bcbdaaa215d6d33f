// trainers: `dq quantize`'s workflow — hand states in, a quantizer folder out: the residual
// VQ-VAE trained on the normalised states (quantizer_trainer.h), the K decoded hand states, every
// input frame's code, a report against the k-means bound (report.txt/.json/.png), provenance.
// The folder's files are listed by `dq quantize --help`; dq reindex (trainers/reindex.h) reads it.
#pragma once
#include <cstdint>
#include <string>

#include "quant/rvq.h"
#include "trainers/hand_data.h"
#include "trainers/quantizer_trainer.h"

namespace dq::trainers {

struct QuantizeOptions {
  std::string input, out;   // dataset / episode / .npy / .csv; the quantizer folder
  HandSelect sel;
  quant::RvqConfig model;
  QuantizerTrainOptions train;
  uint64_t seed = 0;
  int dim = 6;              // expected joints per state (0: any)
  int kmeans_restarts = 4;  // k-means runs for the report's bound
  bool force = false;       // replace a quantizer already in `out`
};

struct QuantizeResult {
  int num_states = 0, codes_used = 0;
  double recon_mse = 0, kmeans_mse = 0, ratio = 0;  // ratio = recon / k-means bound
};

// Throws dq::Error naming the input on unusable states (too few distinct for K, wrong width,
// non-finite) or an output folder that already holds a quantizer (unless force);
// dq::UsageError on an invalid model configuration.
QuantizeResult quantize_hand_states(QuantizeOptions o);

}  // namespace dq::trainers
