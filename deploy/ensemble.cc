#include "deploy/ensemble.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace dq::deploy {

EnsembleMode parse_ensemble_mode(const std::string& s) {
  if (s == "new") return EnsembleMode::kNew;
  if (s == "old") return EnsembleMode::kOld;
  if (s == "avg") return EnsembleMode::kAvg;
  if (s == "act") return EnsembleMode::kAct;
  if (s == "hato") return EnsembleMode::kHato;
  throw UsageError("ensemble mode must be new, old, avg, act or hato (got '" + s + "')");
}

const char* to_string(EnsembleMode m) {
  switch (m) {
    case EnsembleMode::kNew: return "new";
    case EnsembleMode::kOld: return "old";
    case EnsembleMode::kAvg: return "avg";
    case EnsembleMode::kAct: return "act";
    case EnsembleMode::kHato: return "hato";
  }
  return "?";
}

TemporalEnsemble::TemporalEnsemble(EnsembleMode mode, int dim, int horizon, int max_chunks, double k, double tau)
    : mode_(mode), dim_(dim), horizon_(horizon), max_chunks_(max_chunks), k_(k), tau_(tau) {
  if (dim < 1 || horizon < 1 || max_chunks < 1) throw UsageError("ensemble needs dim, horizon and max_chunks >= 1");
  values_.assign(static_cast<size_t>(horizon) * max_chunks * dim, 0.0);
  chunk_t_.assign(static_cast<size_t>(horizon) * max_chunks, 0);
  count_.assign(horizon, 0);
  slot_t_.assign(horizon, -1);
  weights_.assign(max_chunks, 0.0);
}

void TemporalEnsemble::reset() {
  std::fill(count_.begin(), count_.end(), 0);
  std::fill(slot_t_.begin(), slot_t_.end(), -1);
}

void TemporalEnsemble::add(const double* chunk, int64_t t0, int skip) {
  for (int h = std::max(0, skip); h < horizon_; ++h) {
    int64_t t = t0 + h;
    int s = static_cast<int>(t % horizon_);
    if (slot_t_[s] != t) {  // the slot held an older step: recycle it
      slot_t_[s] = t;
      count_[s] = 0;
    }
    int c = count_[s];
    if (c == max_chunks_) {  // full: drop the oldest chunk's entry (shift left)
      for (int j = 1; j < c; ++j) {
        chunk_t_[s * max_chunks_ + j - 1] = chunk_t_[s * max_chunks_ + j];
        std::copy_n(&values_[(static_cast<size_t>(s) * max_chunks_ + j) * dim_], dim_,
                    &values_[(static_cast<size_t>(s) * max_chunks_ + j - 1) * dim_]);
      }
      c = max_chunks_ - 1;
    }
    chunk_t_[s * max_chunks_ + c] = t0;
    std::copy_n(chunk + static_cast<size_t>(h) * dim_, dim_, &values_[(static_cast<size_t>(s) * max_chunks_ + c) * dim_]);
    count_[s] = c + 1;
  }
}

bool TemporalEnsemble::get(int64_t t, double* out) {
  int s = static_cast<int>(t % horizon_);
  if (t < 0 || slot_t_[s] != t || count_[s] == 0) return false;
  const int n = count_[s];
  const double* v = &values_[static_cast<size_t>(s) * max_chunks_ * dim_];
  const int64_t* tc = &chunk_t_[static_cast<size_t>(s) * max_chunks_];
  // Entries are in insertion order, i.e. oldest chunk first.
  if (mode_ == EnsembleMode::kNew || n == 1) {
    std::copy_n(v + static_cast<size_t>(n - 1) * dim_, dim_, out);
    return true;
  }
  if (mode_ == EnsembleMode::kOld) {
    std::copy_n(v, dim_, out);
    return true;
  }
  double total = 0;
  for (int j = 0; j < n; ++j) {
    double age = static_cast<double>(t - tc[j]);
    weights_[j] = mode_ == EnsembleMode::kAvg ? 1.0 : mode_ == EnsembleMode::kAct ? std::exp(-k_ * age) : std::pow(tau_, age);
    total += weights_[j];
  }
  for (int d = 0; d < dim_; ++d) {
    double acc = 0;
    for (int j = 0; j < n; ++j) acc += weights_[j] * v[static_cast<size_t>(j) * dim_ + d];
    out[d] = acc / total;
  }
  return true;
}

}  // namespace dq::deploy
