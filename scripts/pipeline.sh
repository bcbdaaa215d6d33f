#!/usr/bin/env bash
# The whole DQ-RISE pipeline for one simulated task, as the paper's Table I compares it:
#   collect demonstrations -> quantize + reindex the hand states -> train the four action
#   schemes (code = DQ-RISE, raw = RISE, separate = RISE-S, classify = DQ-RISE-C) -> evaluate
#   each over the same trials -> one comparison table (OUT/eval/results.md).
#
# Usage: scripts/pipeline.sh [options]
#   --task T          simulated task (pick_place, open_jar, open_oven, pour, toast_bread) [pick_place]
#   --data DIR        use this dataset instead of collecting one
#   --episodes N      demonstrations to collect                        [50]
#   --resolution WxH  camera resolution for collect and eval           [160x120]
#   --trials N        evaluation trials per policy                     [20]
#   --epochs N        training epochs per scheme                       [the config's]
#   --config C        training config: sim, small, default or a YAML   [sim]
#   --schemes "S..."  schemes to train and compare                     ["code raw separate classify"]
#   --set K=V         extra dq train override (repeatable)
#   --jobs N          parallel processes for collect and eval          [2]
#   --max-steps N     control ticks per evaluation trial               [300]
#   --out DIR         output folder                                    [out/pipeline]
# Env DQ (default build/cli/dq) is the dq binary. Every stage writes provenance.json; an
# interrupted run can be rerun with the same options: finished stages are kept, training
# resumes from its last checkpoint, evaluation from its last trial.
set -euo pipefail
cd "$(dirname "$0")/.."
DQ="${DQ:-build/cli/dq}"
task=pick_place data="" episodes=50 resolution=160x120 trials=20 epochs="" config=sim
schemes="code raw separate classify" jobs=2 out=out/pipeline max_steps=300
sets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --task) task="$2"; shift 2 ;;
    --data) data="$2"; shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --resolution) resolution="$2"; shift 2 ;;
    --trials) trials="$2"; shift 2 ;;
    --epochs) epochs="$2"; shift 2 ;;
    --config) config="$2"; shift 2 ;;
    --schemes) schemes="$2"; shift 2 ;;
    --set) sets+=(--set "$2"); shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --max-steps) max_steps="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,25p' "$0"; exit 0 ;;
    *) echo "pipeline: error: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[ -x "$DQ" ] || { echo "pipeline: error: $DQ: not built (run scripts/build.sh)" >&2; exit 1; }
width="${resolution%x*}" height="${resolution#*x}"
mkdir -p "$out"
start=$(date +%s)
stage() { echo "== [$(( $(date +%s) - start ))s] $*"; }

if [ -z "$data" ]; then
  data="$out/data"
  if [ ! -f "$data/index.json" ]; then
    stage "collect $episodes $task demonstrations"
    "$DQ" collect --backend sim --task "$task" --operator scripted --episodes "$episodes" --seed 0 \
      --resolution "$resolution" --jobs "$jobs" --out "$data"
  fi
else
  # Work on hard links of the given dataset: derived data (hand codes, cloud caches) goes to
  # the copy, the original recordings stay as they are.
  if [ ! -f "$out/data/index.json" ]; then
    stage "link $data into $out/data"
    "$DQ" --quiet data merge "$data" -o "$out/data"
  fi
  data="$out/data"
fi
"$DQ" data info "$data"
"$DQ" data validate "$data" > "$out/validate.txt" || { cat "$out/validate.txt"; exit 1; }

if [ ! -f "$out/quant/reindex.json" ]; then
  stage "quantize + reindex the hand states"
  "$DQ" quantize "$data" -o "$out/quant" --force
  "$DQ" reindex "$data" -q "$out/quant"
fi

policies=""
for s in $schemes; do
  run="$out/runs/$s"
  if [ -f "$run/run.json" ] && [ -d "$run/checkpoints" ] && [ -n "$(ls "$run/checkpoints")" ]; then
    stage "train $s (resume)"
    "$DQ" train --resume "$run" ${epochs:+--epochs "$epochs"}
  else
    stage "train $s"
    rm -rf "$run"
    "$DQ" train --data "$data" --quant "$out/quant" --hand "$s" --config "$config" ${epochs:+--epochs "$epochs"} \
      --out "$run" "${sets[@]}"
  fi
  case "$s" in code) name=DQ-RISE ;; raw) name=RISE ;; separate) name=RISE-S ;; classify) name=DQ-RISE-C ;; *) name="$s" ;; esac
  policies+="  - {name: $name, ckpt: $run}"$'\n'
done

case "$task" in
  pick_place) phases="[grasp, place]" ;;
  open_jar | open_oven) phases="[hook, open]" ;;
  pour) phases="[grasp, pour]" ;;
  toast_bread) phases="[grasp, insert, press]" ;;
  *) echo "pipeline: error: no phase list for task '$task' (edit scripts/pipeline.sh)" >&2; exit 2 ;;
esac
cat > "$out/protocol.yaml" <<YAML
task: $task
trials: $trials
seed_start: 100000     # placements never seen in the demonstrations (seeds 0..)
phases: $phases
max_steps: $max_steps
policies:
$policies
YAML
stage "evaluate: $trials trials per policy"
"$DQ" eval "$out/protocol.yaml" --out "$out/eval" --jobs "$jobs" --width "$width" --height "$height"
stage "done: $out/eval/results.md"
