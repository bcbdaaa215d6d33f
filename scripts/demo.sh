#!/usr/bin/env bash
# Quick start command 1: installs the dependencies, builds, and runs the main job on the bundled
# sample data: check the recordings, then a reduced pipeline (quantize + reindex the hand states,
# train DQ-RISE and RISE with the tiny demo configuration, evaluate both in simulation, write
# the comparison table), then evaluate the shipped trained DQ-RISE policy with videos.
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

scripts/pipeline.sh --data "$data" --out out/demo --config trainers/configs/demo.yaml \
  --schemes "code raw" --epochs 4 --trials 4 --max-steps 150 --resolution 96x72 --jobs 2
echo "== results (out/demo/eval/results.md):"
cat out/demo/eval/results.md

# A policy that does the task: DQ-RISE trained with --config sim on 50 demonstrations (see its
# README.md), over the first 5 of the unseen placements docs/results/sim-table1.md uses.
policy=sample_data/policies/pick_place_dqrise
mkdir -p out/demo/shipped
cat > out/demo/shipped/protocol.yaml <<YAML
task: pick_place
trials: 5
seed_start: 100000
phases: [grasp, place]
max_steps: 300
policies:
  - {name: DQ-RISE (shipped), ckpt: $policy}
YAML
echo "== the shipped policy $policy over 5 unseen placements (videos: out/demo/shipped/videos/)"
"$DQ" eval out/demo/shipped/protocol.yaml --out out/demo/shipped --jobs 2 --video
cat out/demo/shipped/results.md
