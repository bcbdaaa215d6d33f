#!/usr/bin/env bash
# Quick start command 1: installs the dependencies, builds, and runs the main job on the bundled
# sample data: check the recordings; evaluate the shipped trained DQ-RISE policy in simulation
# with a browser-playable video and a plot per trial; then a reduced pipeline from scratch
# (quantize + reindex the hand states, train DQ-RISE and RISE with the tiny demo configuration
# for 4 epochs, evaluate both, write the comparison table) — that shows the pipeline's stages,
# not a working policy (expect 0%). Each evaluation prints its table once.
# Outputs under out/demo/. Usage: scripts/demo.sh   (as root, Debian 12)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
export DQ="${DQ_BUILD_DIR:-build}/cli/dq"
data=sample_data/pick_place

echo "== dq data info $data"
"$DQ" data info "$data"
echo "== dq data validate $data"
"$DQ" data validate "$data"

# A policy that does the task: DQ-RISE trained with --config sim on 50 demonstrations (see its
# README.md), over the first 5 of the unseen placements docs/results/sim-table1.md uses.
policy=sample_data/policies/pick_place_dqrise
shipped=out/demo/shipped
mkdir -p "$shipped"
cat > "$shipped/protocol.yaml" <<YAML
task: pick_place
trials: 5
seed_start: 100000
phases: [grasp, place]
max_steps: 300
policies:
  - {name: DQ-RISE (shipped), ckpt: $policy}
YAML
echo "== 1. the shipped policy $policy over 5 unseen placements"
"$DQ" eval "$shipped/protocol.yaml" --out "$shipped" --jobs 2 --video

echo "== 2. the pipeline from scratch on $data (tiny config, 4 epochs: expect 0%)"
scripts/pipeline.sh --data "$data" --out out/demo --config trainers/configs/demo.yaml \
  --schemes "code raw" --epochs 4 --trials 4 --max-steps 150 --resolution 96x72 --jobs 2

videos="$shipped/videos/DQ-RISE (shipped)"
echo "== done"
echo "the shipped policy's table:  $shipped/results.md"
echo "its trial videos (H.264, open in a browser) and top-view plots:  $videos/trial_*.mp4, trial_*_plot.png"
echo "the pipeline's table:  out/demo/eval/results.md (its runs: out/demo/runs/)"
echo "to open them in a browser (a page on 127.0.0.1; the URL is printed, Ctrl-C stops): $DQ view $shipped   (also: $DQ view out/demo/runs/code, $DQ view $data)"
