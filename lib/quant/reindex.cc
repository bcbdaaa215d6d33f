#include "quant/reindex.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numeric>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"

namespace dq::quant {

Reindexing reindex_codes(const Eigen::MatrixXd& raw, const Eigen::MatrixXd& codebook, bool keep_vq_order) {
  if (raw.cols() != codebook.cols())
    throw Error(fmt::format("reindex: hand states have {} joints, the codebook {}", raw.cols(), codebook.cols()));
  Reindexing r;
  r.pca = fit_pca(raw);
  r.pc1 = r.pca.project(codebook, 0);
  const int K = static_cast<int>(codebook.rows());
  r.order.resize(K);
  std::iota(r.order.begin(), r.order.end(), 0);
  if (!keep_vq_order)
    std::stable_sort(r.order.begin(), r.order.end(), [&](int a, int b) { return r.pc1[a] < r.pc1[b]; });
  r.index_of_code.assign(K, 0);
  for (int i = 0; i < K; ++i) r.index_of_code[r.order[i]] = i;
  return r;
}

double mean_neighbour_distance(const Eigen::MatrixXd& cb, const std::vector<int>& order) {
  if (order.size() < 2) return 0;
  double s = 0;
  for (size_t i = 0; i + 1 < order.size(); ++i) s += (cb.row(order[i + 1]) - cb.row(order[i])).norm();
  return s / static_cast<double>(order.size() - 1);
}

double index_to_scaled(int index, int k) { return k <= 1 ? 0.0 : -1.0 + 2.0 * index / (k - 1); }

int scaled_to_index(double v, int k) {
  if (k <= 1) return 0;
  if (!std::isfinite(v)) v = v > 0 ? 1.0 : -1.0;  // NaN -> -1 side (the first index)
  double f = (v + 1.0) * 0.5 * (k - 1);
  long i = std::lround(f);
  return static_cast<int>(std::clamp<long>(i, 0, k - 1));
}

HandCodebook::HandCodebook(Eigen::MatrixXd s, std::vector<int> c) : states_(std::move(s)), codes_(std::move(c)) {
  if (static_cast<int64_t>(codes_.size()) != states_.rows() || states_.rows() == 0)
    throw Error(fmt::format("hand codebook: {} codes for {} states", codes_.size(), states_.rows()));
}

void HandCodebook::hand_state_for(double v, double* out) const {
  int i = nearest_index(v);
  for (int64_t j = 0; j < states_.cols(); ++j) out[j] = states_(i, j);
}

HandCodebook HandCodebook::from_json(const nlohmann::json& j, const std::string& where) {
  try {
    if (j.value("format", "") != "dq.reindex") throw Error(where, "not a dq reindex.json");
    const auto& codes = j.at("codes");
    int K = static_cast<int>(codes.size());
    if (K == 0) throw Error(where, "reindex.json has no codes");
    int D = static_cast<int>(codes[0].at("hand_state").size());
    Eigen::MatrixXd s(K, D);
    std::vector<int> c(K);
    for (int i = 0; i < K; ++i) {
      if (codes[i].at("index").get<int>() != i) throw Error(where, fmt::format("codes[{}] is not index {}", i, i));
      auto h = codes[i].at("hand_state").get<std::vector<double>>();
      if (static_cast<int>(h.size()) != D) throw Error(where, fmt::format("codes[{}] has {} joints, not {}", i, h.size(), D));
      for (int d = 0; d < D; ++d) s(i, d) = h[d];
      c[i] = codes[i].at("code").get<int>();
    }
    return HandCodebook(std::move(s), std::move(c));
  } catch (const nlohmann::json::exception& e) {
    throw Error(where, std::string("malformed reindex.json: ") + e.what());
  }
}

HandCodebook HandCodebook::load(const std::string& dir) {
  std::string p = (std::filesystem::path(dir) / "reindex.json").string();
  if (!std::filesystem::exists(p)) throw Error(p, "no re-index in this quantizer folder (run dq reindex first)");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(fs::read_file(p));
  } catch (const nlohmann::json::exception& e) {
    throw Error(p, std::string("not valid JSON: ") + e.what());
  }
  return from_json(j, p);
}

}  // namespace dq::quant
