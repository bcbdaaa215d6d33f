#include "quant/rvq.h"

#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "nn/checkpoint.h"

namespace dq::quant {

// ---- config ---------------------------------------------------------------------------

int RvqConfig::num_states() const {
  int k = 1;
  for (int l = 0; l < layers; ++l) k *= codes;
  return k;
}

void RvqConfig::validate() const {
  if (input_dim < 1) throw UsageError(fmt::format("input dimension {} must be >= 1", input_dim));
  if (layers < 1 || layers > 8) throw UsageError(fmt::format("quantizer layers {} must be in 1..8", layers));
  if (codes < 1 || codes > 4096) throw UsageError(fmt::format("quantizer codes {} must be in 1..4096", codes));
  if (std::pow(static_cast<double>(codes), layers) > 1e6)
    throw UsageError(fmt::format("quantizer codes {} ^ layers {} is too many hand states", codes, layers));
  if (latent_dim < 1) throw UsageError(fmt::format("quantizer latent size {} must be >= 1", latent_dim));
  if (hidden < 1) throw UsageError(fmt::format("quantizer hidden size {} must be >= 1", hidden));
  if (depth < 0 || depth > 16) throw UsageError(fmt::format("quantizer depth {} must be in 0..16", depth));
  if (!(beta >= 0) || !(gamma >= 0)) throw UsageError(fmt::format("quantizer beta {} / gamma {} must be >= 0", beta, gamma));
  nn::parse_activation(activation);
}

nlohmann::json RvqConfig::to_json() const {
  return {{"input_dim", input_dim}, {"layers", layers},   {"codes", codes},         {"num_states", num_states()},
          {"latent_dim", latent_dim}, {"hidden", hidden}, {"depth", depth},         {"activation", activation},
          {"beta", beta},           {"gamma", gamma}};
}

RvqConfig RvqConfig::from_json(const nlohmann::json& j, const std::string& where) {
  RvqConfig c;
  try {
    c.input_dim = j.at("input_dim").get<int>();
    c.layers = j.at("layers").get<int>();
    c.codes = j.at("codes").get<int>();
    c.latent_dim = j.at("latent_dim").get<int>();
    c.hidden = j.at("hidden").get<int>();
    c.depth = j.at("depth").get<int>();
    c.activation = j.at("activation").get<std::string>();
    c.beta = j.at("beta").get<double>();
    c.gamma = j.at("gamma").get<double>();
    c.validate();
  } catch (const nlohmann::json::exception& e) {
    throw Error(where, std::string("bad quantizer config: ") + e.what());
  } catch (const UsageError& e) {
    throw Error(where, std::string("bad quantizer config: ") + e.what());
  }
  return c;
}

// ---- normalisation --------------------------------------------------------------------

Normalizer Normalizer::fit(const Eigen::MatrixXd& x, double min_std) {
  Normalizer n;
  const int64_t d = x.cols();
  n.mean = x.colwise().mean().transpose();
  n.scale.resize(d);
  n.constant.assign(d, false);
  for (int64_t j = 0; j < d; ++j) {
    double var = (x.col(j).array() - n.mean[j]).square().mean();
    double sd = std::sqrt(var);
    if (!(sd > min_std)) {
      n.constant[j] = true;
      n.scale[j] = 1;
    } else {
      n.scale[j] = sd;
    }
  }
  return n;
}

Eigen::MatrixXd Normalizer::apply(const Eigen::MatrixXd& x) const {
  Eigen::MatrixXd z = (x.rowwise() - mean.transpose()).array().rowwise() / scale.transpose().array();
  for (size_t j = 0; j < constant.size(); ++j)
    if (constant[j]) z.col(j).setZero();
  return z;
}

Eigen::MatrixXd Normalizer::invert(const Eigen::MatrixXd& z) const {
  Eigen::MatrixXd x = (z.array().rowwise() * scale.transpose().array()).matrix().rowwise() + mean.transpose();
  for (size_t j = 0; j < constant.size(); ++j)
    if (constant[j]) x.col(j).setConstant(mean[j]);
  return x;
}

nlohmann::json Normalizer::to_json() const {
  std::vector<double> m(mean.data(), mean.data() + mean.size()), s(scale.data(), scale.data() + scale.size());
  return {{"kind", "per_joint_zscore"}, {"mean", m}, {"scale", s}, {"constant", constant}};
}

Normalizer Normalizer::from_json(const nlohmann::json& j, const std::string& where) {
  Normalizer n;
  try {
    auto m = j.at("mean").get<std::vector<double>>();
    auto s = j.at("scale").get<std::vector<double>>();
    n.constant = j.at("constant").get<std::vector<bool>>();
    if (m.size() != s.size() || m.size() != n.constant.size())
      throw Error(where, "normalisation arrays differ in length");
    n.mean = Eigen::Map<Eigen::VectorXd>(m.data(), m.size());
    n.scale = Eigen::Map<Eigen::VectorXd>(s.data(), s.size());
  } catch (const nlohmann::json::exception& e) {
    throw Error(where, std::string("bad normalisation: ") + e.what());
  }
  return n;
}

// ---- model ----------------------------------------------------------------------------

namespace {
std::vector<int64_t> mlp_dims(int64_t in, int64_t hidden, int depth, int64_t out) {
  std::vector<int64_t> d{in};
  for (int i = 0; i < depth; ++i) d.push_back(hidden);
  d.push_back(out);
  return d;
}
}  // namespace

ResidualVQVAE::ResidualVQVAE(const RvqConfig& c, Rng& rng) : cfg_(c) {
  cfg_.validate();
  auto act = nn::parse_activation(c.activation);
  encoder_ = std::make_unique<nn::MLP>(mlp_dims(c.input_dim, c.hidden, c.depth, c.latent_dim), act, rng);
  decoder_ = std::make_unique<nn::MLP>(mlp_dims(c.latent_dim, c.hidden, c.depth, c.input_dim), act, rng);
  register_module("encoder", encoder_.get());
  register_module("decoder", decoder_.get());
  for (int l = 0; l < c.layers; ++l)
    codebooks_.push_back(
        register_parameter("codebooks." + std::to_string(l), nn::uniform_tensor({c.codes, c.latent_dim}, 1.0 / c.codes, rng)));
}

IndexTensor ResidualVQVAE::nearest(const Tensor& r, int layer) const {
  const Tensor& cb = codebooks_[layer].value();
  int64_t n = r.size(0), e = r.size(1), C = cb.size(0);
  IndexTensor idx(Shape{n});
  const float* pr = r.data();
  const float* pc = cb.data();
  for (int64_t i = 0; i < n; ++i) {
    float best = std::numeric_limits<float>::infinity();
    int64_t bi = 0;
    for (int64_t c = 0; c < C; ++c) {
      float d = 0;
      for (int64_t j = 0; j < e; ++j) {
        float t = pr[i * e + j] - pc[c * e + j];
        d += t * t;
      }
      if (d < best) {
        best = d;
        bi = c;
      }
    }
    idx[i] = bi;
  }
  return idx;
}

ResidualVQVAE::Output ResidualVQVAE::forward(const Tensor& xt) {
  if (xt.dim() != 2 || xt.size(1) != cfg_.input_dim)
    throw Error(fmt::format("rvq: input {} is not [N, {}]", xt.shape().str(), cfg_.input_dim));
  Output o;
  Var x(xt);
  Var ze = encoder_->forward(x);
  int64_t n = xt.size(0);
  o.codes = IndexTensor(Shape{n, cfg_.layers});
  Var r = ze, zq, vq;
  for (int l = 0; l < cfg_.layers; ++l) {
    o.residuals.push_back(r.value());
    IndexTensor idx = nearest(r.value(), l);
    for (int64_t i = 0; i < n; ++i) o.codes[i * cfg_.layers + l] = idx[i];
    Var q = ag::gather(codebooks_[l], 0, idx);
    zq = zq.defined() ? ag::add(zq, q) : q;
    if (l + 1 < cfg_.layers) r = ag::sub(r, ag::stop_gradient(q));
  }
  // The paper's loss on the full quantization z_q = sum_l q_l (not per layer: a per-layer
  // commitment would pull z_e onto q_0 alone and fight the later layers).
  vq = ag::add(ag::mul_scalar(ag::mse_loss(ag::stop_gradient(ze), zq), cfg_.beta),
               ag::mul_scalar(ag::mse_loss(ze, ag::stop_gradient(zq)), cfg_.gamma));
  o.recon = decoder_->forward(ag::straight_through(ze, zq));
  o.recon_loss = ag::mse_loss(o.recon, x);
  o.vq_loss = vq;
  o.loss = ag::add(o.recon_loss, vq);
  return o;
}

IndexTensor ResidualVQVAE::encode(const Tensor& x) const {
  ag::NoGrad ng;
  return encode_latent(encoder_->forward(Var(x)).value());
}

IndexTensor ResidualVQVAE::encode_latent(const Tensor& z) const {
  Tensor r = z.clone();
  int64_t n = z.size(0), e = cfg_.latent_dim;
  IndexTensor codes(Shape{n, cfg_.layers});
  for (int l = 0; l < cfg_.layers; ++l) {
    IndexTensor idx = nearest(r, l);
    const Tensor& cb = codebooks_[l].value();
    for (int64_t i = 0; i < n; ++i) {
      codes[i * cfg_.layers + l] = idx[i];
      for (int64_t j = 0; j < e; ++j) r[i * e + j] -= cb[idx[i] * e + j];
    }
  }
  return codes;
}

std::vector<int64_t> ResidualVQVAE::encode_combined(const Tensor& x) const {
  IndexTensor c = encode(x);
  std::vector<int64_t> out(static_cast<size_t>(x.size(0)));
  for (size_t i = 0; i < out.size(); ++i) out[i] = combine(c.data() + i * cfg_.layers);
  return out;
}

int64_t ResidualVQVAE::combine(const int64_t* lc) const {
  int64_t k = 0;
  for (int l = 0; l < cfg_.layers; ++l) k = k * cfg_.codes + lc[l];
  return k;
}

std::vector<int64_t> ResidualVQVAE::split(int64_t k) const {
  std::vector<int64_t> lc(cfg_.layers);
  for (int l = cfg_.layers - 1; l >= 0; --l) {
    lc[l] = k % cfg_.codes;
    k /= cfg_.codes;
  }
  return lc;
}

Tensor ResidualVQVAE::decode_all() const {
  ag::NoGrad ng;
  int64_t K = cfg_.num_states(), e = cfg_.latent_dim;
  Tensor z = Tensor::zeros(Shape{K, e});
  for (int64_t k = 0; k < K; ++k) {
    auto lc = split(k);
    for (int l = 0; l < cfg_.layers; ++l)
      for (int64_t j = 0; j < e; ++j) z[k * e + j] += codebooks_[l].value()[lc[l] * e + j];
  }
  return decoder_->forward(Var(z)).value().clone();
}

Tensor to_tensor(const Eigen::MatrixXd& m) {
  Tensor t(Shape{m.rows(), m.cols()});
  t.mat(m.rows(), m.cols()) = m.cast<float>();
  return t;
}

Eigen::MatrixXd to_matrix(const Tensor& t) {
  int64_t cols = t.dim() >= 2 ? t.size(-1) : 1;
  return t.mat(t.numel() / cols, cols).cast<double>();
}

// ---- saved quantizer ------------------------------------------------------------------

Quantizer Quantizer::load(const std::string& dir) {
  Quantizer q;
  q.dir_ = dir;
  std::string jpath = (std::filesystem::path(dir) / "model.json").string();
  std::string wpath = (std::filesystem::path(dir) / "model.safetensors").string();
  if (!std::filesystem::exists(jpath))
    throw Error(jpath, "not a quantizer folder (no model.json; make one with dq quantize)");
  try {
    q.meta_ = nlohmann::json::parse(fs::read_file(jpath));
  } catch (const nlohmann::json::exception& e) {
    throw Error(jpath, std::string("not valid JSON: ") + e.what());
  }
  if (q.meta_.value("format", "") != "dq.quantizer") throw Error(jpath, "not a dq quantizer model.json");
  q.cfg_ = RvqConfig::from_json(q.meta_.at("config"), jpath);
  q.norm_ = Normalizer::from_json(q.meta_.at("normalization"), jpath);
  if (q.norm_.mean.size() != q.cfg_.input_dim) throw Error(jpath, "normalisation does not match input_dim");
  Rng rng(0);
  q.model_ = std::make_shared<ResidualVQVAE>(q.cfg_, rng);
  nn::load_safetensors(*q.model_, wpath);
  q.hash_ = sha256_file(wpath);
  q.codebook_ = q.norm_.invert(to_matrix(q.model_->decode_all()));
  return q;
}

std::vector<int64_t> Quantizer::encode(const Eigen::MatrixXd& raw) const {
  if (raw.cols() != cfg_.input_dim)
    throw Error(fmt::format("quantizer: states have {} columns, the model takes {}", raw.cols(), cfg_.input_dim));
  return model_->encode_combined(to_tensor(norm_.apply(raw)));
}

}  // namespace dq::quant
