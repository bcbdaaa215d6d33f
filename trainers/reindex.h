// trainers: `dq reindex`'s workflow — the quantizer's K hand states ordered along the first
// principal component of the RAW hand states (paper §III-C; quant/reindex.h holds the numerics)
// and every frame relabelled with its ordered index: <quantizer>/reindex.json (+ report, plot,
// provenance) and, for a dataset, derived/hand_index and derived/hand_code of each episode
// (provenance citing the quantizer's and reindex.json's hashes); for a plain array,
// hand_index.npy / hand_code.npy in the quantizer folder.
#pragma once
#include <cstdint>
#include <string>

#include "trainers/hand_data.h"

namespace dq::trainers {

struct ReindexOptions {
  std::string input, quantizer;
  std::string order = "pc1";         // pc1 (re-index) | vq (keep the VQ order: the ablation)
  std::string label_field = "action";  // the frame field relabelled: action | state
  HandSelect sel;  // the states the PCA runs on (empty field: the quantizer's)
};

struct ReindexResult {
  double pc1_explained = 0;                // PC1's explained variance ratio
  double neighbour_pc1 = 0, neighbour_vq = 0;  // mean distance between consecutive indices, per order
  int64_t frames_labelled = 0;
};

// Throws dq::UsageError on a bad order / label field, dq::Error naming the input or the quantizer
// on unreadable or mismatched data.
ReindexResult reindex_hand_states(ReindexOptions o);

}  // namespace dq::trainers
