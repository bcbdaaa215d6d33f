// dq/quant: the residual VQ-VAE on raw hand states (paper §III-B) and the saved quantizer.
//
// A hand state s (D = 6 joints, normalised per joint) is encoded by an MLP into z_e; layer
// l of L quantizes the residual r_l (r_0 = z_e) to its nearest code q_l among C codes and
// passes r_{l+1} = r_l - q_l on; z_q = sum_l q_l is decoded by an MLP to s_hat. The loss is
//   ||s - s_hat||^2 + beta * ||sg[z_e] - z_q||^2 + gamma * ||z_e - sg[z_q]||^2
// (each term a mean over elements; the paper's form, on the full z_q), with the straight-through estimator carrying the
// reconstruction gradient from z_q to z_e. The K = C^L code combinations are the K hand
// states; combined code k = sum_l c_l * C^(L-1-l) (layer 0 most significant).
#pragma once
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "nn/layers.h"

namespace dq::quant {

using ag::Var;

struct RvqConfig {
  int input_dim = 6;
  int layers = 2;       // L
  int codes = 4;        // C per layer
  int latent_dim = 8;   // E
  int hidden = 64;      // width of the encoder/decoder hidden layers
  int depth = 1;        // hidden layers in each of encoder and decoder
  std::string activation = "relu";
  double beta = 1.67;   // codebook term ||sg[z_e] - z_q||^2
  double gamma = 1.67;  // commitment term ||z_e - sg[z_q]||^2
  int num_states() const;  // K = C^L
  // Throws dq::UsageError naming the bad value.
  void validate() const;
  nlohmann::json to_json() const;
  static RvqConfig from_json(const nlohmann::json& j, const std::string& where);
};

// Per-joint z-score normalisation. A joint whose spread is below `min_std` never moves: it
// is marked constant, its scale is 1, and it is reproduced exactly by its mean.
struct Normalizer {
  Eigen::VectorXd mean, scale;
  std::vector<bool> constant;
  static Normalizer fit(const Eigen::MatrixXd& x, double min_std = 1e-6);
  Eigen::MatrixXd apply(const Eigen::MatrixXd& x) const;
  Eigen::MatrixXd invert(const Eigen::MatrixXd& z) const;
  nlohmann::json to_json() const;
  static Normalizer from_json(const nlohmann::json& j, const std::string& where);
};

class ResidualVQVAE : public nn::Module {
 public:
  ResidualVQVAE(const RvqConfig& c, Rng& rng);
  const RvqConfig& config() const { return cfg_; }
  nn::MLP& encoder() { return *encoder_; }
  nn::MLP& decoder() { return *decoder_; }
  const std::vector<Var>& codebooks() const { return codebooks_; }  // L x [C, E], "codebooks.<l>"

  struct Output {
    Var loss, recon_loss, vq_loss, recon;
    IndexTensor codes;               // [N, L] per-layer code
    std::vector<Tensor> residuals;   // r_l, input of layer l, [N, E] each
  };
  // x: normalised states [N, D]. Records the graph when grad is enabled.
  Output forward(const Tensor& x);
  // Without grad: per-layer codes [N, L] and the combined code of each row.
  IndexTensor encode(const Tensor& x) const;
  std::vector<int64_t> encode_combined(const Tensor& x) const;
  // Residual quantization of latents z [N, E] (no encoder): per-layer codes [N, L].
  IndexTensor encode_latent(const Tensor& z) const;
  // Decoded states of every combined code, [K, D], normalised units.
  Tensor decode_all() const;
  // Nearest code of each row of r [N, E] in codebook l.
  IndexTensor nearest(const Tensor& r, int layer) const;
  int64_t combine(const int64_t* layer_codes) const;
  std::vector<int64_t> split(int64_t k) const;

 private:
  RvqConfig cfg_;
  std::unique_ptr<nn::MLP> encoder_, decoder_;
  std::vector<Var> codebooks_;
};

// Converts between Eigen (double, rows = samples) and float tensors.
Tensor to_tensor(const Eigen::MatrixXd& m);
Eigen::MatrixXd to_matrix(const Tensor& t);

// A trained quantizer as saved by `dq quantize` (model.json + model.safetensors).
class Quantizer {
 public:
  static Quantizer load(const std::string& dir);
  const RvqConfig& config() const { return cfg_; }
  const Normalizer& normalizer() const { return norm_; }
  const nlohmann::json& meta() const { return meta_; }
  // K x D decoded hand states in raw units (the codebook).
  const Eigen::MatrixXd& codebook() const { return codebook_; }
  // Combined code of each raw hand state (rows).
  std::vector<int64_t> encode(const Eigen::MatrixXd& raw) const;
  // SHA-256 of model.safetensors: what derived labels cite.
  const std::string& model_hash() const { return hash_; }
  const std::string& dir() const { return dir_; }

 private:
  std::string dir_, hash_;
  RvqConfig cfg_;
  Normalizer norm_;
  nlohmann::json meta_;
  std::shared_ptr<ResidualVQVAE> model_;
  Eigen::MatrixXd codebook_;
};

}  // namespace dq::quant
