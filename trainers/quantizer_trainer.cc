#include "trainers/quantizer_trainer.h"

#include <algorithm>
#include <chrono>
#include <numeric>

#include <Eigen/SVD>

#include <fmt/format.h>

#include "core/error.h"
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

void init_from_kmeans_states(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm, int sample, int warm_steps,
                             double lr, Rng& rng) {
  const auto& cfg = m.config();
  const int K = cfg.num_states(), L = cfg.layers, C = cfg.codes, E = cfg.latent_dim;
  Eigen::MatrixXd s = sample_rows(xnorm, sample, rng);
  if (s.rows() < K) throw Error(fmt::format("quantizer init: {} states for {} codes", s.rows(), K));
  auto km = quant::kmeans(s, K, rng, 2, 50);
  // Clusters ordered along the first principal axis of their centres get consecutive
  // combined codes, so clusters sharing a layer-0 code are neighbours.
  Eigen::MatrixXd cc = km.centers.rowwise() - km.centers.colwise().mean();
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(cc, Eigen::ComputeThinV);
  Eigen::VectorXd proj = cc * svd.matrixV().col(0);
  std::vector<int> rank(K);
  std::iota(rank.begin(), rank.end(), 0);
  std::sort(rank.begin(), rank.end(), [&](int a, int b) { return proj[a] < proj[b]; });
  std::vector<int64_t> code_of_cluster(K);
  for (int r = 0; r < K; ++r) code_of_cluster[rank[r]] = r;
  // Codebooks: random directions, each layer at half the scale of the previous one, so the
  // K sums are distinct and layer l + 1 refines layer l.
  for (int l = 0; l < L; ++l) {
    Var cb = m.codebooks()[l];
    float* p = cb.mutable_value().data();
    for (int i = 0; i < C * E; ++i) p[i] = static_cast<float>(rng.normal() * std::pow(0.5, l));
  }
  Tensor grid = Tensor::zeros(Shape{K, E});
  for (int k = 0; k < K; ++k) {
    auto lc = m.split(k);
    for (int l = 0; l < L; ++l)
      for (int j = 0; j < E; ++j) grid[k * E + j] += m.codebooks()[l].value()[lc[l] * E + j];
  }
  // Warm start: the encoder maps each state to its cluster's grid point and the decoder
  // maps grid points back to the states.
  std::vector<Var> params = m.encoder().parameters();
  for (auto& v : m.decoder().parameters()) params.push_back(v);
  optim::Adam adam(params, lr);
  const int64_t n = s.rows(), d = s.cols();
  const int64_t bs = std::min<int64_t>(256, n);
  for (int step = 0; step < warm_steps; ++step) {
    Tensor xb(Shape{bs, d}), zb(Shape{bs, E});
    for (int64_t i = 0; i < bs; ++i) {
      int64_t row = static_cast<int64_t>(rng.below(n));
      for (int64_t j = 0; j < d; ++j) xb[i * d + j] = static_cast<float>(s(row, j));
      int64_t k = code_of_cluster[km.assignment[row]];
      std::copy_n(grid.data() + k * E, E, zb.data() + i * E);
    }
    adam.zero_grad();
    Var loss = ag::add(ag::mse_loss(m.encoder().forward(Var(xb)), Var(zb)),
                       ag::mse_loss(m.decoder().forward(Var(zb)), Var(xb)));
    loss.backward();
    adam.step();
  }
}

QuantizerTrainStats train_quantizer(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm,
                                    const QuantizerTrainOptions& opt, Rng& rng,
                                    const std::function<void(int, double)>& on_epoch) {
  if (opt.batch < 1) throw UsageError(fmt::format("--batch {} must be >= 1", opt.batch));
  if (opt.epochs < 0) throw UsageError(fmt::format("--epochs {} must be >= 0", opt.epochs));
  if (!(opt.lr > 0)) throw UsageError(fmt::format("--lr {} must be > 0", opt.lr));
  auto t0 = std::chrono::steady_clock::now();
  QuantizerTrainStats st;
  if (opt.init == "kmeans-states") init_from_kmeans_states(m, xnorm, opt.init_sample, opt.warm_steps, 1e-3, rng);
  else if (opt.init == "kmeans") init_codebooks_kmeans(m, xnorm, opt.init_sample, rng);
  else if (opt.init != "random") throw UsageError("--init must be kmeans-states, kmeans or random, got '" + opt.init + "'");
  m.train();
  optim::Adam adam(m.parameters(), opt.lr);
  const int64_t n = xnorm.rows(), d = xnorm.cols();
  const int L = m.config().layers, C = m.config().codes, E = m.config().latent_dim;
  // Row-major float copy of the data, gathered into batches.
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> data = xnorm.cast<float>();
  std::vector<int64_t> perm(n);
  std::iota(perm.begin(), perm.end(), 0);
  int reseed_until = opt.reseed_until >= 0 ? opt.reseed_until : static_cast<int>(opt.epochs * 0.9);
  std::vector<int64_t> usage(static_cast<size_t>(L) * C);
  for (int ep = 0; ep < opt.epochs; ++ep) {
    for (int64_t i = n - 1; i > 0; --i) std::swap(perm[i], perm[rng.below(i + 1)]);
    std::fill(usage.begin(), usage.end(), 0);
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
      last = std::move(o);
    }
    st.epoch_loss.push_back(sl / n);
    st.epoch_recon.push_back(sr / n);
    st.epoch_vq.push_back(sv / n);
    if (opt.reseed_dead && ep < reseed_until) {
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
    if (on_epoch) on_epoch(ep, st.epoch_loss.back());
  }
  m.eval();
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return st;
}

}  // namespace dq::trainers
