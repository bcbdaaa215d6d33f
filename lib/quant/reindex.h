// dq/quant: continuous relaxation of the K hand-state codes (paper §III-C): order the
// decoded states along the first principal component of the RAW hand states, so that
// neighbouring indices are similar hand configurations; and the run-time mapping back
// (continuous policy output -> nearest code -> hand state) used by deploy.
#pragma once
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "quant/pca.h"

namespace dq::quant {

struct Reindexing {
  std::vector<int> order;          // order[i] = VQ code placed at index i
  std::vector<int> index_of_code;  // inverse of order
  Eigen::VectorXd pc1;             // projection of each code's hand state on PC1 (by VQ code)
  Pca pca;                         // of the raw hand states
};

// keep_vq_order: the ablation (index = VQ code), PCA still reported.
Reindexing reindex_codes(const Eigen::MatrixXd& raw_states, const Eigen::MatrixXd& codebook, bool keep_vq_order);

// Mean Euclidean joint-space distance between the hand states of consecutive indices.
double mean_neighbour_distance(const Eigen::MatrixXd& codebook, const std::vector<int>& order);

// index in [0, K) <-> value in [-1, 1] (the scale the diffusion policy predicts).
double index_to_scaled(int index, int num_states);
int scaled_to_index(double value, int num_states);  // nearest, clamped

// The ordered hand states, loaded from <quantizer>/reindex.json (written by dq reindex).
class HandCodebook {
 public:
  static HandCodebook load(const std::string& quantizer_dir);
  static HandCodebook from_json(const nlohmann::json& j, const std::string& where);
  // states.row(i) = hand state at index i; codes[i] its VQ code.
  HandCodebook(Eigen::MatrixXd ordered_states, std::vector<int> codes);
  int num_states() const { return static_cast<int>(states_.rows()); }
  int nearest_index(double scaled_value) const { return scaled_to_index(scaled_value, num_states()); }
  // Hand state (raw joint units) of an index / of the nearest index to a continuous value.
  Eigen::VectorXd hand_state(int index) const { return states_.row(index).transpose(); }
  Eigen::VectorXd hand_state_for(double scaled_value) const { return hand_state(nearest_index(scaled_value)); }
  // Allocation-free variant for control loops: writes D values.
  void hand_state_for(double scaled_value, double* out) const;
  int code(int index) const { return codes_[index]; }
  const Eigen::MatrixXd& states() const { return states_; }

 private:
  Eigen::MatrixXd states_;
  std::vector<int> codes_;
};

}  // namespace dq::quant
