// deploy: temporal ensembling of overlapping action chunks.
//
// The policy predicts a chunk of H actions every few control steps; several chunks then cover
// the same step. For step t the candidates are the chunks' actions for t, and the mode picks
// or blends them (the semantics of RISE's utils/ensemble.py):
//   new   the most recent chunk's action          old   the oldest chunk's action
//   avg   the mean                                 act   weights exp(-k * (t - t_chunk))
//   hato  weights tau^(t - t_chunk)
// (act and hato weight newer chunks more; ACT's paper weights the oldest most, exp(-k * i)
// with i = 0 the oldest — with k = 0.01 the difference is below 1% per step.) Vectors are
// blended component-wise: a 6-D rotation is re-orthonormalised when converted to a matrix.
// Storage is allocated at construction; add() and get() do not allocate.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace dq::deploy {

enum class EnsembleMode { kNew, kOld, kAvg, kAct, kHato };
EnsembleMode parse_ensemble_mode(const std::string& s);  // throws dq::UsageError
const char* to_string(EnsembleMode m);

class TemporalEnsemble {
 public:
  // dim: action size; horizon: chunk length; max_chunks: most chunks that can cover one step
  // (ceil(horizon / replan interval)).
  TemporalEnsemble(EnsembleMode mode, int dim, int horizon, int max_chunks, double k = 0.01, double tau = 0.5);

  // Adds a chunk whose first action is for step t0 (row-major horizon x dim). t0 must not
  // decrease between calls; steps before the last get() are ignored.
  // skip: the first `skip` steps are dropped (a chunk delivered `skip` ticks after its
  // observation, by asynchronous inference: its step `skip` is the one for the current tick).
  void add(const double* chunk, int64_t t0, int skip = 0);
  // Writes the ensembled action for step t into out (dim values); false if no chunk covers t.
  // t must not decrease between calls.
  bool get(int64_t t, double* out);
  void reset();
  int dim() const { return dim_; }

 private:
  struct Entry {
    int64_t t_chunk;
    int offset;  // into values_
  };
  EnsembleMode mode_;
  int dim_, horizon_, max_chunks_;
  double k_, tau_;
  // Ring of horizon slots, each holding up to max_chunks entries.
  std::vector<double> values_;   // horizon * max_chunks * dim
  std::vector<int64_t> chunk_t_; // horizon * max_chunks
  std::vector<int> count_;       // horizon
  std::vector<int64_t> slot_t_;  // step each slot currently holds (-1 = none)
  std::vector<double> weights_;  // max_chunks
};

}  // namespace dq::deploy
