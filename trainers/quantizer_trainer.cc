#include "trainers/quantizer_trainer.h"

#include <algorithm>
#include <chrono>
#include <numeric>
#include <tuple>

#include <Eigen/SVD>

#include <fmt/format.h>

#include "core/error.h"
#include "core/log.h"
#include "optim/optim.h"
#include "quant/kmeans.h"

namespace dq::trainers {
using ag::Var;

namespace {
Eigen::MatrixXd sample_rows(const Eigen::MatrixXd& x, int n, Rng& rng) {
  if (x.rows() <= n) return x;
  std::vector<int64_t> idx(x.rows());
  std::iota(idx.begin(), idx.end(), 0);
  for (int i = 0; i < n; ++i) std::swap(idx[i], idx[i + rng.below(x.rows() - i)]);
  Eigen::MatrixXd s(n, x.cols());
  for (int i = 0; i < n; ++i) s.row(i) = x.row(idx[i]);
  return s;
}
}  // namespace

void init_codebooks_kmeans(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm, int sample, Rng& rng) {
  ag::NoGrad ng;
  Eigen::MatrixXd s = sample_rows(xnorm, sample, rng);
  Eigen::MatrixXd r = quant::to_matrix(m.encoder().forward(ag::Var(quant::to_tensor(s))).value());
  const int C = m.config().codes;
  for (size_t l = 0; l < m.codebooks().size(); ++l) {
    Var cb = m.codebooks()[l];
    Eigen::MatrixXd centers;
    if (r.rows() >= C) {
      centers = quant::kmeans(r, C, rng, 2, 50).centers;
    } else {
      centers = Eigen::MatrixXd::Zero(C, r.cols());
      for (int c = 0; c < C; ++c) centers.row(c) = r.row(c % r.rows());
    }
    cb.mutable_value().mat(C, r.cols()) = centers.cast<float>();
    // Residual for the next layer.
    Tensor rt = quant::to_tensor(r);
    IndexTensor idx = m.nearest(rt, static_cast<int>(l));
    for (int64_t i = 0; i < r.rows(); ++i) r.row(i) -= centers.row(idx[i]);
  }
}

namespace {
// The latent sum of codes for every combined code, [K, E].
Tensor code_grid(quant::ResidualVQVAE& m) {
  const auto& cfg = m.config();
  const int K = cfg.num_states(), L = cfg.layers, E = cfg.latent_dim;
  Tensor grid = Tensor::zeros(Shape{K, E});
  for (int k = 0; k < K; ++k) {
    auto lc = m.split(k);
    for (int l = 0; l < L; ++l)
      for (int j = 0; j < E; ++j) grid[k * E + j] += m.codebooks()[l].value()[lc[l] * E + j];
  }
  return grid;
}

// Makes every code combination reachable by the residual quantizer: the latent sum of
// its codes must quantize back to it (layer 0 must pick its own code first). Shrinks the
// deeper codebooks until that holds (at most 20 halvings). Returns the shrink factor.
double ensure_reachable(quant::ResidualVQVAE& m) {
  ag::NoGrad ng;
  const int K = m.config().num_states(), L = m.config().layers;
  double factor = 1;
  for (int attempt = 0; attempt < 20; ++attempt) {
    Tensor grid = code_grid(m);
    IndexTensor back = m.encode_latent(grid);
    bool ok = true;
    for (int k = 0; k < K && ok; ++k) ok = m.combine(back.data() + k * L) == k;
    if (ok) break;
    for (int l = 1; l < L; ++l) {
      Var cb = m.codebooks()[l];
      cb.mutable_value().arr() *= 0.7f;
    }
    factor *= 0.7;
  }
  return factor;
}

// Trains encoder and decoder so that state s(i) maps to the grid point of code target[i]
// and back (mse both ways), `steps` Adam steps on random batches.
void warm_start(quant::ResidualVQVAE& m, const Eigen::MatrixXd& s, const std::vector<int64_t>& target, int steps,
                double lr, Rng& rng) {
  const int E = m.config().latent_dim;
  ensure_reachable(m);
  Tensor grid = code_grid(m);
  std::vector<Var> params = m.encoder().parameters();
  for (auto& v : m.decoder().parameters()) params.push_back(v);
  optim::Adam adam(params, lr);
  const int64_t n = s.rows(), d = s.cols();
  const int64_t bs = std::min<int64_t>(256, n);
  for (int step = 0; step < steps; ++step) {
    Tensor xb(Shape{bs, d}), zb(Shape{bs, E});
    for (int64_t i = 0; i < bs; ++i) {
      int64_t row = static_cast<int64_t>(rng.below(n));
      for (int64_t j = 0; j < d; ++j) xb[i * d + j] = static_cast<float>(s(row, j));
      std::copy_n(grid.data() + target[row] * E, E, zb.data() + i * E);
    }
    adam.zero_grad();
    Var loss = ag::add(ag::mse_loss(m.encoder().forward(Var(xb)), Var(zb)),
                       ag::mse_loss(m.decoder().forward(Var(zb)), Var(xb)));
    loss.backward();
    adam.step();
  }
}

// Lloyd iterations in state space from the given centres; an empty cluster takes the
// point farthest from its centre. Returns the assignment.
std::vector<int64_t> lloyd(const Eigen::MatrixXd& s, Eigen::MatrixXd& centers, int iters) {
  const int64_t n = s.rows();
  const int K = static_cast<int>(centers.rows());
  std::vector<int64_t> a(n, 0);
  Eigen::VectorXd dist(n);
  for (int it = 0; it <= iters; ++it) {
    for (int64_t i = 0; i < n; ++i) {
      double best = INFINITY;
      for (int k = 0; k < K; ++k) {
        double dd = (s.row(i) - centers.row(k)).squaredNorm();
        if (dd < best) {
          best = dd;
          a[i] = k;
        }
      }
      dist[i] = best;
    }
    if (it == iters) break;
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(K, s.cols());
    std::vector<int64_t> cnt(K, 0);
    for (int64_t i = 0; i < n; ++i) {
      sum.row(a[i]) += s.row(i);
      ++cnt[a[i]];
    }
    for (int k = 0; k < K; ++k) {
      if (cnt[k]) {
        centers.row(k) = sum.row(k) / static_cast<double>(cnt[k]);
      } else {
        Eigen::Index far;
        dist.maxCoeff(&far);
        centers.row(k) = s.row(far);
        dist[far] = 0;
      }
    }
  }
  return a;
}
}  // namespace

void init_from_kmeans_states(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm, int sample, int warm_steps,
                             double lr, Rng& rng) {
  const auto& cfg = m.config();
  const int K = cfg.num_states(), L = cfg.layers, C = cfg.codes, E = cfg.latent_dim;
  Eigen::MatrixXd s = sample_rows(xnorm, sample, rng);
  if (s.rows() < K) throw Error(fmt::format("quantizer init: {} states for {} codes", s.rows(), K));
  auto km = quant::kmeans(s, K, rng, 2, 50);
  // Embed the centres in the latent space geometry-preserving: the first min(D, E) principal
  // axes of the centres (zero-padded when E > D).
  const int64_t D = s.cols();
  Eigen::RowVectorXd mu = km.centers.colwise().mean();
  Eigen::MatrixXd cc = km.centers.rowwise() - mu;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(cc, Eigen::ComputeThinV);
  int64_t keep = std::min<int64_t>(std::min<int64_t>(D, E), svd.matrixV().cols());
  Eigen::MatrixXd emb = Eigen::MatrixXd::Zero(K, E);
  emb.leftCols(keep) = cc * svd.matrixV().leftCols(keep);
  // Residual k-means of the embedded centres gives codebooks whose sums approximate them;
  // every cluster then takes a distinct code combination, cheapest first.
  Eigen::MatrixXd r = emb;
  for (int l = 0; l < L; ++l) {
    Eigen::MatrixXd cb = r.rows() >= C ? quant::kmeans(r, C, rng, 4, 50).centers : Eigen::MatrixXd::Zero(C, E);
    if (l > 0) cb *= 0.9;  // keep the sums reachable (layer 0 decides first)
    Var v = m.codebooks()[l];
    v.mutable_value().mat(C, E) = cb.cast<float>();
    for (int64_t i = 0; i < r.rows(); ++i) {
      Eigen::Index best;
      (cb.rowwise() - r.row(i)).rowwise().squaredNorm().minCoeff(&best);
      r.row(i) -= cb.row(best);
    }
  }
  ensure_reachable(m);
  Tensor grid = code_grid(m);
  Eigen::MatrixXd g = quant::to_matrix(grid);
  std::vector<std::tuple<double, int, int>> cost;  // (distance, cluster, code)
  for (int c = 0; c < K; ++c)
    for (int k = 0; k < K; ++k) cost.emplace_back((emb.row(c) - g.row(k)).squaredNorm(), c, k);
  std::sort(cost.begin(), cost.end());
  std::vector<int64_t> code_of_cluster(K, -1);
  std::vector<bool> taken(K, false);
  for (auto& [dist, c, k] : cost)
    if (code_of_cluster[c] < 0 && !taken[k]) {
      code_of_cluster[c] = k;
      taken[k] = true;
    }
  // Warm start: the encoder maps each state to its cluster's code point and the decoder maps
  // code points back to the states.
  std::vector<int64_t> target(s.rows());
  for (int64_t i = 0; i < s.rows(); ++i) target[i] = code_of_cluster[km.assignment[i]];
  warm_start(m, s, target, warm_steps, lr, rng);
}

int reseed_combined_codes(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm, int sample, int steps, double lr,
                          Rng& rng) {
  Eigen::MatrixXd s = sample_rows(xnorm, sample, rng);
  std::vector<int64_t> target;
  int dead = 0;
  {
    ag::NoGrad ng;
    Eigen::MatrixXd centers = quant::to_matrix(m.decode_all());
    std::vector<int64_t> cur = m.encode_combined(quant::to_tensor(s));
    std::vector<int64_t> cnt(centers.rows(), 0);
    for (auto c : cur) ++cnt[c];
    dead = static_cast<int>(std::count(cnt.begin(), cnt.end(), 0));
    if (dead == 0) return 0;
    // Lloyd in state space from the decoded states: unused codes take the worst-served
    // states, and every state is assigned to its nearest decoded state.
    target = lloyd(s, centers, 5);
  }
  warm_start(m, s, target, steps, lr, rng);
  return dead;
}

QuantizerTrainStats train_quantizer(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm,
                                    const QuantizerTrainOptions& opt, Rng& rng,
                                    const std::function<void(int, double)>& on_epoch) {
  if (opt.batch < 1) throw UsageError(fmt::format("batch {} must be >= 1", opt.batch));
  if (opt.epochs < 0) throw UsageError(fmt::format("epochs {} must be >= 0", opt.epochs));
  if (!(opt.lr > 0)) throw UsageError(fmt::format("learning rate {} must be > 0", opt.lr));
  auto t0 = std::chrono::steady_clock::now();
  QuantizerTrainStats st;
  if (opt.init == "kmeans-states") init_from_kmeans_states(m, xnorm, opt.init_sample, opt.warm_steps, 1e-3, rng);
  else if (opt.init == "kmeans") init_codebooks_kmeans(m, xnorm, opt.init_sample, rng);
  else if (opt.init != "random") throw UsageError("init must be kmeans-states, kmeans or random, got '" + opt.init + "'");
  m.train();
  optim::Adam adam(m.parameters(), opt.lr);
  const int64_t n = xnorm.rows(), d = xnorm.cols();
  const int L = m.config().layers, C = m.config().codes, E = m.config().latent_dim;
  // Row-major float copy of the data, gathered into batches.
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> data = xnorm.cast<float>();
  std::vector<int64_t> perm(n);
  std::iota(perm.begin(), perm.end(), 0);
  int reseed_until = opt.reseed_until >= 0 ? opt.reseed_until : static_cast<int>(opt.epochs * 0.9);
  std::vector<int64_t> usage(static_cast<size_t>(L) * C), combined(m.config().num_states());
  int last_combined = -1000000;
  auto train_epoch = [&](int ep, bool may_reseed) {
    for (int64_t i = n - 1; i > 0; --i) std::swap(perm[i], perm[rng.below(i + 1)]);
    std::fill(usage.begin(), usage.end(), 0);
    std::fill(combined.begin(), combined.end(), 0);
    double sl = 0, sr = 0, sv = 0;
    quant::ResidualVQVAE::Output last;
    for (int64_t b0 = 0; b0 < n; b0 += opt.batch) {
      int64_t bn = std::min<int64_t>(opt.batch, n - b0);
      Tensor xb(Shape{bn, d});
      for (int64_t i = 0; i < bn; ++i) std::copy_n(data.row(perm[b0 + i]).data(), d, xb.data() + i * d);
      adam.zero_grad();
      auto o = m.forward(xb);
      o.loss.backward();
      adam.step();
      ++st.steps;
      sl += o.loss.item() * bn;
      sr += o.recon_loss.item() * bn;
      sv += o.vq_loss.item() * bn;
      for (int64_t i = 0; i < bn * L; ++i) ++usage[(i % L) * C + o.codes[i]];
      for (int64_t i = 0; i < bn; ++i) ++combined[m.combine(o.codes.data() + i * L)];
      last = std::move(o);
    }
    st.epoch_loss.push_back(sl / n);
    st.epoch_recon.push_back(sr / n);
    st.epoch_vq.push_back(sv / n);
    if (may_reseed) {
      // Each dead code takes the residual (from the last batch) worst served by its code.
      for (int l = 0; l < L; ++l) {
        std::vector<int> dead;
        for (int c = 0; c < C; ++c)
          if (usage[l * C + c] == 0) dead.push_back(c);
        if (dead.empty()) continue;
        const Tensor& r = last.residuals[l];
        int64_t bn = r.size(0);
        Var cb = m.codebooks()[l];
        float* pc = cb.mutable_value().data();
        std::vector<std::pair<float, int64_t>> err(bn);
        for (int64_t i = 0; i < bn; ++i) {
          int64_t c = last.codes[i * L + l];
          float e = 0;
          for (int j = 0; j < E; ++j) {
            float t = r[i * E + j] - pc[c * E + j];
            e += t * t;
          }
          err[i] = {e, i};
        }
        std::sort(err.begin(), err.end(), [](auto& a, auto& b) { return a.first > b.first || (a.first == b.first && a.second < b.second); });
        for (size_t k = 0; k < dead.size() && k < err.size(); ++k) {
          int64_t row = err[k].second;
          for (int j = 0; j < E; ++j) pc[dead[k] * E + j] = r[row * E + j];
          ++st.reseeded;
        }
      }
    }
    // Code combinations no state uses: re-seed them in state space (see reseed_combined_codes).
    bool unused = std::count(combined.begin(), combined.end(), 0) > 0;
    if (may_reseed && unused && ep - last_combined >= opt.reseed_interval && n >= m.config().num_states()) {
      int dead = reseed_combined_codes(m, xnorm, opt.init_sample, opt.reseed_steps, 1e-3, rng);
      st.reseeded += dead;
      log::verbose("epoch {}: {} unused code combinations re-seeded", ep, dead);
      st.combined_reseeds += dead > 0;
      last_combined = ep;
    }
  };
  // The model is scored on all the data every eval_every epochs (codes used, then the MSE
  // through the codes); the best scoring parameters are kept and restored at the end.
  std::vector<Var> params = m.parameters();
  std::vector<Tensor> best;
  int best_used = -1;
  double best_mse = INFINITY;
  auto evaluate = [&](int ep) {
    ag::NoGrad ng;
    std::vector<int64_t> codes = m.encode_combined(quant::to_tensor(xnorm));
    Eigen::MatrixXd dec = quant::to_matrix(m.decode_all());
    std::vector<int64_t> cnt(dec.rows(), 0);
    double se = 0;
    for (int64_t i = 0; i < n; ++i) {
      ++cnt[codes[i]];
      se += (xnorm.row(i) - dec.row(codes[i])).squaredNorm();
    }
    int used = static_cast<int>(std::count_if(cnt.begin(), cnt.end(), [](int64_t c) { return c > 0; }));
    double mse = se / static_cast<double>(n * d);
    if (used > best_used || (used == best_used && mse < best_mse)) {
      best_used = used;
      best_mse = mse;
      st.best_epoch = ep;
      best.clear();
      for (auto& p : params) best.push_back(p.value().clone());
    }
    return used;
  };
  for (int ep = 0; ep < opt.epochs; ++ep) {
    train_epoch(ep, opt.reseed_dead && ep < reseed_until);
    if (opt.eval_every > 0 && ((ep + 1) % opt.eval_every == 0 || ep + 1 == opt.epochs)) evaluate(ep + 1);
    if (on_epoch) on_epoch(ep, st.epoch_loss.back());
  }
  // Codes can fall out of use again after the last re-seed: check on all the data, re-seed
  // and fine-tune for a few epochs, a bounded number of times.
  for (int attempt = 0; opt.reseed_dead && opt.epochs > 0 && attempt < opt.final_repairs; ++attempt) {
    std::vector<int64_t> codes = m.encode_combined(quant::to_tensor(xnorm));
    std::vector<int64_t> cnt(m.config().num_states(), 0);
    for (auto c : codes) ++cnt[c];
    int dead = static_cast<int>(std::count(cnt.begin(), cnt.end(), 0));
    if (dead == 0 || n < m.config().num_states()) break;
    if (opt.eval_every > 0 && best_used == m.config().num_states()) break;  // the kept parameters use them all
    st.reseeded += reseed_combined_codes(m, xnorm, opt.init_sample, opt.reseed_steps, 1e-3, rng);
    ++st.combined_reseeds;
    int tail = std::max(10, opt.epochs / 20);
    log::verbose("{} code combinations unused after training: re-seeded, fine-tuning {} epochs", dead, tail);
    for (int e = 0; e < tail; ++e) train_epoch(opt.epochs + st.repair_epochs + e, false);
    st.repair_epochs += tail;
    if (opt.eval_every > 0) evaluate(opt.epochs + st.repair_epochs);
  }
  if (!best.empty())
    for (size_t i = 0; i < params.size(); ++i) {
      Var p = params[i];
      std::copy_n(best[i].data(), best[i].numel(), p.mutable_value().data());
    }
  m.eval();
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return st;
}

}  // namespace dq::trainers
