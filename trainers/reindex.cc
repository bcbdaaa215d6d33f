#include "trainers/reindex.h"

#include <filesystem>
#include <numeric>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "quant/reindex.h"
#include "quant/rvq.h"
#include "trainers/plots.h"

namespace dq::trainers {

namespace stdfs = std::filesystem;

namespace {

std::vector<double> vec(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }

// Per frame: the VQ code's ordered index and that index scaled to [-1, 1].
struct Labels {
  std::vector<int32_t> index;
  std::vector<float> scaled;
};
Labels labels(const std::vector<int64_t>& codes, const std::vector<int>& index_of_code, int K) {
  Labels l;
  for (int64_t c : codes) {
    l.index.push_back(index_of_code[c]);
    l.scaled.push_back(static_cast<float>(quant::index_to_scaled(l.index.back(), K)));
  }
  return l;
}

}  // namespace

ReindexResult reindex_hand_states(ReindexOptions o) {
  if (o.order != "pc1" && o.order != "vq") throw UsageError("order must be pc1 or vq, got '" + o.order + "'");
  if (o.label_field != "state" && o.label_field != "action")
    throw UsageError("label field must be state or action, got '" + o.label_field + "'");
  quant::Quantizer q = quant::Quantizer::load(o.quantizer);
  const Eigen::MatrixXd& cb = q.codebook();
  const int K = static_cast<int>(cb.rows());
  if (o.sel.field.empty()) o.sel.field = q.meta().at("input").value("field", "state");
  HandStates hs = load_hand_states(o.input, o.sel);
  if (hs.x.cols() != cb.cols())
    throw Error(o.input, fmt::format("hand states have {} joints, the quantizer {}", hs.x.cols(), cb.cols()));

  // ---- PCA on the raw states, order the codes ------------------------------------------
  quant::Reindexing r = quant::reindex_codes(hs.x, cb, o.order == "vq");
  std::vector<int> vq_order(K);
  std::iota(vq_order.begin(), vq_order.end(), 0);
  std::vector<int> pc1_order = o.order == "vq" ? quant::reindex_codes(hs.x, cb, false).order : r.order;
  double d_new = quant::mean_neighbour_distance(cb, pc1_order), d_vq = quant::mean_neighbour_distance(cb, vq_order);

  nlohmann::json codes = nlohmann::json::array();
  for (int i = 0; i < K; ++i) {
    int c = r.order[i];
    codes.push_back({{"index", i},
                     {"code", c},
                     {"scaled", quant::index_to_scaled(i, K)},
                     {"pc1", r.pc1[c]},
                     {"hand_state", vec(cb.row(c).transpose())}});
  }
  std::string reindex_path = (stdfs::path(o.quantizer) / "reindex.json").string();
  nlohmann::json prov = make_provenance({{"hand_states", o.input, hs.hash, {{"kind", hs.kind}, {"frames", hs.x.rows()}}},
                                         {"quantizer", o.quantizer, q.model_hash()}},
                                        {{"stage", "reindex"}});
  nlohmann::json rj = {{"format", "dq.reindex"},
                       {"version", 1},
                       {"order", o.order},
                       {"num_states", K},
                       {"joint_names", q.meta().value("joint_names", nlohmann::json::array())},
                       {"scaled", "index i -> -1 + 2 i / (K - 1); value -> nearest index (rounded, clamped)"},
                       {"pca",
                        {{"fit_on", "raw hand states"},
                         {"frames", hs.x.rows()},
                         {"mean", vec(r.pca.mean)},
                         {"axis", vec(r.pca.components.col(0))},
                         {"explained_variance_ratio", r.pca.explained[0]},
                         {"variance", vec(r.pca.variance)},
                         {"explained_variance_ratios", vec(r.pca.explained)}}},
                       {"codes", codes},
                       {"index_of_code", r.index_of_code},
                       {"mean_neighbour_distance", {{"pc1_order", d_new}, {"vq_order", d_vq}}},
                       {"quantizer_model_sha256", q.model_hash()},
                       {"provenance", prov}};
  fs::atomic_write(reindex_path, rj.dump(2) + "\n");
  std::string reindex_hash = sha256_file(reindex_path);

  // ---- relabel every frame ---------------------------------------------------------------
  int64_t labelled = 0;
  nlohmann::json label_prov = {{"producer", "dq reindex"},
                               {"quantizer", o.quantizer},
                               {"quantizer_model_sha256", q.model_hash()},
                               {"reindex_sha256", reindex_hash},
                               {"order", o.order},
                               {"num_states", K},
                               {"field", o.label_field},
                               {"command", command_line_string()}};
  if (!hs.episode_dirs.empty()) {
    Progress prog("relabel", static_cast<int64_t>(hs.episode_dirs.size()), "episodes");
    for (const auto& dir : hs.episode_dirs) {
      auto ep = episode::Episode::open(dir);
      Eigen::MatrixXd h = o.label_field == "action" ? ep.hand_actions() : ep.hand_states();
      check_finite_nonempty(h.rows() ? h : Eigen::MatrixXd::Zero(1, cb.cols()), dir);
      const Labels l = labels(h.rows() ? q.encode(h) : std::vector<int64_t>{}, r.index_of_code, K);
      const int64_t n = static_cast<int64_t>(l.index.size());
      episode::write_derived(ep, "hand_index", npy::serialize(npy::from_int32(l.index, {n})), label_prov);
      episode::write_derived(ep, "hand_code", npy::serialize(npy::from_floats(l.scaled, {n})), label_prov);
      labelled += n;
      prog.advance();
    }
    prog.finish();
  } else {  // a plain array: labels go into the quantizer folder
    const Labels l = labels(q.encode(hs.x), r.index_of_code, K);
    const int64_t n = static_cast<int64_t>(l.index.size());
    npy::save((stdfs::path(o.quantizer) / "hand_index.npy").string(), npy::from_int32(l.index, {n}));
    npy::save((stdfs::path(o.quantizer) / "hand_code.npy").string(), npy::from_floats(l.scaled, {n}));
    labelled = n;
  }

  // ---- report -----------------------------------------------------------------------------
  std::string txt = fmt::format(
      "dq reindex report\n"
      "order                    {}\n"
      "PCA on                   {} raw hand states of {}\n"
      "PC1 explained variance   {:.4f}\n"
      "PC1 axis                 {}\n"
      "mean neighbour distance  {:.6g} in PC1 order, {:.6g} in VQ order (joint space, between consecutive indices)\n"
      "frames relabelled        {} ({})\n"
      "index: code  pc1  hand state\n",
      o.order, hs.x.rows(), o.input, r.pca.explained[0], nlohmann::json(vec(r.pca.components.col(0))).dump(), d_new,
      d_vq, labelled, hs.episode_dirs.empty() ? "hand_index.npy, hand_code.npy in the quantizer folder"
                                               : "derived/hand_index, derived/hand_code of each episode");
  for (int i = 0; i < K; ++i) {
    int c = r.order[i];
    txt += fmt::format("{:5d}: {:4d}  {:+.4f} ", i, c, r.pc1[c]);
    for (int64_t j = 0; j < cb.cols(); ++j) txt += fmt::format(" {:.4f}", cb(c, j));
    txt += "\n";
  }
  fs::atomic_write(stdfs::path(o.quantizer) / "reindex_report.txt", txt);
  nlohmann::json names = q.meta().value("joint_names", nlohmann::json::array());
  std::vector<Series> lines;
  for (int64_t j = 0; j < cb.cols(); ++j) {
    Series s;
    s.label = j < static_cast<int64_t>(names.size()) ? names[j].get<std::string>() : fmt::format("joint {}", j);
    for (int i = 0; i < K; ++i) s.y.push_back(cb(r.order[i], j));
    lines.push_back(s);
  }
  std::vector<std::string> ticks;
  for (int i = 0; i < K; ++i) ticks.push_back(std::to_string(r.order[i]));
  ProfilePanel pp{fmt::format("hand states in {} order (x: index, tick = VQ code; PC1 explains {:.1f}%)",
                                        o.order == "vq" ? "VQ" : "PC1", 100 * r.pca.explained[0]),
                            "index", lines, ticks};
  save_panels((stdfs::path(o.quantizer) / "reindex.png").string(), {}, {}, {pp});
  fs::atomic_write(stdfs::path(o.quantizer) / "reindex_provenance.json", prov.dump(2) + "\n");
  return {r.pca.explained[0], d_new, d_vq, labelled};
}


}  // namespace dq::trainers
