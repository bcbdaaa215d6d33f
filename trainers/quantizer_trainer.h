// trainers: the residual VQ-VAE training loop — k-means++ codebook initialisation from
// the data, Adam on shuffled mini-batches, and re-seeding of dead codes.
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/rng.h"
#include "quant/rvq.h"

namespace dq::trainers {

struct QuantizerTrainOptions {
  double lr = 3e-4;
  int batch = 256;
  int epochs = 1500;
  // "kmeans-states": k-means++ (K clusters) on the states; each cluster gets one code
  //   combination and the encoder/decoder are warm-started to map clusters to their code
  //   (all K codes start in use); "kmeans": k-means++ on the latents of each layer;
  //   "random": codebooks as constructed.
  std::string init = "kmeans-states";
  int init_sample = 4096;    // rows used for the initialisation
  int warm_steps = 2000;     // warm-start steps of "kmeans-states"
  bool reseed_dead = true;   // a code unused for a whole epoch moves onto a badly-quantized residual
  int reseed_until = -1;     // last epoch that may re-seed (-1: 90% of the epochs)
  int reseed_interval = 20;  // epochs between re-seeds of unused code combinations
  int reseed_steps = 500;    // warm-start steps of such a re-seed
  // After the last epoch: while code combinations are unused on the data, re-seed them and
  // fine-tune max(10, epochs / 20) epochs, at most this many times.
  int final_repairs = 3;
  // Every eval_every epochs (and at the end) the model is scored on all the data: number of
  // codes used, then MSE through the codes. The best scoring parameters are the result
  // (0: the last parameters).
  int eval_every = 10;
};

struct QuantizerTrainStats {
  std::vector<double> epoch_loss, epoch_recon, epoch_vq;  // per epoch (incl. repair epochs), mean over rows
  int64_t steps = 0;
  int64_t reseeded = 0;  // dead codes (per layer) and unused combinations re-seeded in total
  int64_t combined_reseeds = 0;  // times unused combinations were re-seeded
  int best_epoch = -1;           // epoch (counting repair epochs) of the parameters returned
  int repair_epochs = 0;         // fine-tuning epochs after the last epoch (see final_repairs)
  double seconds = 0;
};

// Initialises the codebooks from the data (k-means++ on z_e, then on each layer's residual).
void init_codebooks_kmeans(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm, int sample, Rng& rng);

// Initialisation "kmeans-states" (see QuantizerTrainOptions::init).
void init_from_kmeans_states(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm, int sample, int warm_steps,
                             double lr, Rng& rng);

// Re-seeds unused code combinations: Lloyd iterations in state space starting from the
// current decoded states (an unused code takes the worst-served states), then a warm start
// of encoder and decoder towards that assignment. Returns the number of unused codes found
// (0: nothing done).
int reseed_combined_codes(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm, int sample, int steps, double lr,
                          Rng& rng);

// Trains m on normalised states (rows). on_epoch(epoch, loss) is called after each epoch.
QuantizerTrainStats train_quantizer(quant::ResidualVQVAE& m, const Eigen::MatrixXd& xnorm,
                                    const QuantizerTrainOptions& opt, Rng& rng,
                                    const std::function<void(int, double)>& on_epoch = {});

}  // namespace dq::trainers
