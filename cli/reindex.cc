// dq reindex: order the quantizer's K hand states along the first principal component of
// the RAW hand states (paper §III-C) and relabel every frame with its ordered index.
#include <memory>

#include "cli/command.h"
#include "core/log.h"
#include "trainers/reindex.h"

namespace dq::cli {
namespace {

using Opts = trainers::ReindexOptions;

int run_reindex(const Opts& o) {
  const trainers::ReindexResult r = trainers::reindex_hand_states(o);
  log::info("PC1 explains {:.1f}% of the variance; neighbour distance {:.4g} (PC1 order) vs {:.4g} (VQ order); {} frames "
            "relabelled",
            100 * r.pc1_explained, r.neighbour_pc1, r.neighbour_vq, r.frames_labelled);
  return 0;
}

CommandSpec spec() {
  return {"reindex",
          "Order the quantizer's hand states along PC1 of the raw hand states and relabel every frame",
          "PCA (on the raw hand states, not the VQ latents) of the input; the K decoded hand states are\n"
          "projected on PC1 and sorted. Writes <quantizer>/reindex.json (index -> code -> hand state, PCA\n"
          "mean/axis/explained variance), reindex_report.txt, reindex.png; and for a dataset the derived\n"
          "data derived/hand_index (ordered index, int32) and derived/hand_code (index scaled to [-1, 1])\n"
          "of every selected episode, citing the quantizer's hash. --order vq keeps the VQ order (ablation).",
          {"dq reindex sample_data/pick_place -q out/quant", "dq reindex dataset/ -q out/quant --order vq"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            o->sel.field.clear();
            app.add_option("input", o->input, "Dataset dir, episode dir, .npy or .csv of hand states")->required();
            app.add_option("-q,--quantizer", o->quantizer, "Quantizer folder (from dq quantize)")->required();
            app.add_option("--order", o->order, "pc1 (re-index) or vq (keep VQ order: ablation)")
                ->capture_default_str()
                ->check(CLI::IsMember({"pc1", "vq"}));
            app.add_option("--task", o->sel.task, "Only episodes of this task");
            app.add_option("--split", o->sel.split, "Only episodes of this split (see dq data split)");
            app.add_option("--part", o->sel.part, "Part of the split: train or val")->capture_default_str();
            app.add_option("--field", o->sel.field, "States for the PCA: state or action (default: the quantizer's)");
            app.add_option("--label-field", o->label_field, "Frame field relabelled: action (commanded) or state")
                ->capture_default_str()
                ->check(CLI::IsMember({"action", "state"}));
            return [o] { return run_reindex(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
