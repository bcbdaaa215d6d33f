#!/usr/bin/env bash
# The paper's Table I in simulation, one (task, scheme) cell at a time.
#
# A cell: collect 50 scripted demonstrations (seeds 0-49; deterministic), quantize and re-index
# their hand states (seed 0), train the scheme with the sim recipe (trainers/configs/sim.yaml,
# one process), evaluate it over 20 placements never seen in the demonstrations (seeds
# 100000-100019, the default), and write the cell's trial JSONs, summary, timings and provenance to
# docs/results/table1/<task>/<scheme>/. Seeds 100000-100019 are the *validation* placements: the sim
# recipe was tuned on them (issue 28). Table I's test placements are 50 trials from seed 300000
# (--seed-start 300000 --trials 50), which nothing may be tuned on; scripts/table1_stats.py
# reports the two sets apart (--placements). The data and run folders stay under --work (not in git).
# Collection and quantization are shared by the cells of a task and kept between runs; a cell
# whose results exist is skipped (delete its folder to redo it). --assemble builds
# docs/results/sim-table1.md from whatever cells are there, so the table grows a part at a time.
#
# Usage: scripts/table1.sh --task T --scheme S [options]     one cell
#        scripts/table1.sh --all [options]                   the test protocol (below): every missing cell
#        scripts/table1.sh --assemble                        the table from the committed cells
# --all runs issue 28's protocol: test placements (50 trials from seed 300000), training seeds
# 233, 234, 235 for pick_place and open_jar (code, raw, separate, classify, code_vq) and 233 for
# open_oven, pour and toast_bread (code, raw, separate), seed by seed so that the table fills evenly.
# Every cell of it must come from one clean binary (set DQ to a copy kept aside; a binary whose
# describe string ends in -dirty is refused unless --allow-dirty). Interrupted, it resumes: a
# training run continues from its last checkpoint, an evaluation from its last trial file.
# Options:
#   --task T        pick_place | open_jar | open_oven | pour | toast_bread
#   --scheme S      code (DQ-RISE) | raw (RISE) | separate (RISE-S) | classify (DQ-RISE-C)
#                   | code_vq (DQ-RISE without re-indexing: dq reindex --order vq)
#   --work DIR      data and runs                            [out/table1]
#   --results DIR   where the cells go                       [docs/results/table1]
#   --jobs N        parallel evaluation processes            [2]
#   --trials N      evaluation trials                        [20]
#   --seed-start N  first evaluation placement seed          [100000: validation; test: 300000]
#   --operator O    scripted (a clean hand; the default) | human (a person's glove: per-finger
#                   lag, noise, glitches, distinct grasp styles, a regrasp; dq collect --help).
#                   | gesture (the hand through five keyed gestures chosen at collection time,
#                   the paper's Q4). A human-hand or gesture cell is the task "<task>-human" /
#                   "<task>-gesture" (its own data and results).
#   --train-seed S  training seed (train.seed); the cell goes to <task>/<scheme>/seed_S/ and its
#                   run to <work>/<task>/runs/<scheme>-seed_S   [the recipe's 233, in <task>/<scheme>/]
#   --allow-dirty   accept a binary built from a modified tree (never for the table's cells)
#   --set K=V       extra dq train override (repeatable; recorded in the cell)
# Env DQ (default build/cli/dq).
set -euo pipefail
cd "$(dirname "$0")/.."
DQ="${DQ:-build/cli/dq}"
task="" scheme="" work=out/table1 results=docs/results/table1 jobs=2 trials=20 seed_start=100000 all=0 assemble=0 operator=scripted
train_seed="" allow_dirty=0
sets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --task) task="$2"; shift 2 ;;
    --scheme) scheme="$2"; shift 2 ;;
    --work) work="$2"; shift 2 ;;
    --results) results="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --trials) trials="$2"; shift 2 ;;
    --seed-start) seed_start="$2"; shift 2 ;;
    --set) sets+=(--set "$2"); shift 2 ;;
    --operator) operator="$2"; shift 2 ;;
    --train-seed) train_seed="$2"; shift 2 ;;
    --allow-dirty) allow_dirty=1; shift ;;
    --all) all=1; shift ;;
    --assemble) assemble=1; shift ;;
    -h|--help) sed -n '2,43p' "$0"; exit 0 ;;
    *) echo "table1: error: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done

if [ "$assemble" = 1 ]; then
  exec python3 scripts/table1_assemble.py "$results" docs/results/sim-table1.md
fi
[ -x "$DQ" ] || { echo "table1: error: $DQ: not built (run scripts/build.sh)" >&2; exit 1; }

case "$seed_start$trials$train_seed" in *[!0-9]*) echo "table1: error: --seed-start, --trials and --train-seed take whole numbers" >&2; exit 2 ;; esac
case "$operator" in scripted|human|gesture) ;; *) echo "table1: error: --operator $operator: scripted, human or gesture" >&2; exit 2 ;; esac
# The binary: its describe string is recorded in every cell; a modified tree's is refused.
dq_version=$("$DQ" --version | head -1)
case "$dq_version" in
  *-dirty\)) if [ "$allow_dirty" = 0 ]; then
      echo "table1: error: $DQ: '$dq_version' was built from a modified tree (commit and build, or --allow-dirty)" >&2; exit 2
    fi ;;
esac
# The cell's task key: the task, or <task>-human / <task>-gesture for another operator.
key_of() { if [ "$operator" = scripted ]; then echo "$1"; else echo "$1-$operator"; fi; }

phases_of() {
  local base="${1%-human}"
  case "${base%-gesture}" in
    pick_place) echo "[grasp, place]" ;;
    open_jar | open_oven) echo "[hook, open]" ;;
    pour) echo "[grasp, pour]" ;;
    toast_bread) echo "[grasp, insert, press]" ;;
    *) echo "table1: error: unknown task '$1' (pick_place, open_jar, open_oven, pour, toast_bread)" >&2; exit 2 ;;
  esac
}
now() { date +%s; }

# Collection + quantization of a task (shared by its cells).
prepare_task() {
  local t="$1" d="$work/$(key_of "$1")"
  if [ ! -f "$d/data/index.json" ]; then
    echo "== [$t] collect 50 demonstrations"
    local s0; s0=$(now)
    rm -rf "$d/data"
    "$DQ" collect --backend sim --task "$t" --operator "$operator" --episodes 50 --seed 0 --resolution 160x120 \
      --jobs "$jobs" --out "$d/data"
    echo "$(( $(now) - s0 ))" > "$d/collect_seconds"
  fi
  if [ ! -f "$d/quant/reindex.json" ]; then
    echo "== [$t] quantize + re-index (PC1 order)"
    local s0; s0=$(now)
    "$DQ" quantize "$d/data" -o "$d/quant" --seed 0 --force
    "$DQ" reindex "$d/data" -q "$d/quant"
    echo "$(( $(now) - s0 ))" > "$d/quantize_seconds"
  fi
  if [ ! -f "$d/quant_vq/reindex.json" ]; then
    # The ablation relabels a hard-linked copy of the recordings (derived data is per dataset).
    echo "== [$t] re-index in VQ order (ablation)"
    rm -rf "$d/data_vq" "$d/quant_vq"
    "$DQ" --quiet data merge "$d/data" -o "$d/data_vq"
    "$DQ" quantize "$d/data_vq" -o "$d/quant_vq" --seed 0 --force
    "$DQ" reindex "$d/data_vq" -q "$d/quant_vq" --order vq
  fi
}

run_cell() {
  local t="$1" s="$2" ts="${3:-$train_seed}" k; k=$(key_of "$1")
  local d="$work/$k" cell="$results/$k/$2" seed_sets=() run_suffix=""
  if [ -n "$ts" ]; then cell="$cell/seed_$ts"; seed_sets=(--set "train.seed=$ts"); run_suffix="-seed_$ts"; fi
  if [ -f "$cell/results.md" ]; then echo "== [$t/$s] done already ($cell)"; return 0; fi
  prepare_task "$t"
  local data="$d/data" quant="$d/quant" hand="$s" name
  case "$s" in
    code) name=DQ-RISE ;;
    raw) name=RISE ;;
    separate) name=RISE-S ;;
    classify) name=DQ-RISE-C ;;
    code_vq) name="DQ-RISE-VQ-order"; data="$d/data_vq"; quant="$d/quant_vq"; hand=code ;;  # the table says "w/o re-index"
    *) echo "table1: error: unknown scheme '$s'" >&2; exit 2 ;;
  esac
  local run="$d/runs/$s$run_suffix" quant_args=()
  case "$hand" in code|classify) quant_args=(--quant "$quant") ;; esac
  local t0; t0=$(now)
  if [ -d "$run/checkpoints" ] && [ -n "$(ls "$run/checkpoints" 2>/dev/null)" ] && [ ! -f "$run/done" ]; then
    echo "== [$t/$s] resume training"
    "$DQ" train --resume "$run"
  elif [ ! -f "$run/done" ]; then
    echo "== [$t/$s] train ($name, --config sim)"
    rm -rf "$run"
    "$DQ" train --data "$data" "${quant_args[@]}" --hand "$hand" --config sim --out "$run" "${seed_sets[@]}" "${sets[@]}"
  fi
  touch "$run/done"
  local t1; t1=$(now)
  echo "== [$t/$s] evaluate over $trials placements from seed $seed_start"
  mkdir -p "$cell"
  cat > "$cell/protocol.yaml" <<YAML
task: $t
trials: $trials
seed_start: $seed_start     # placements never seen in the demonstrations (seeds 0-49); 100000-: validation, 300000-: test
phases: $(phases_of "$t")
max_steps: 300
policies:
  - {name: "$name", ckpt: $run}
YAML
  "$DQ" eval "$cell/protocol.yaml" --out "$cell/eval" --jobs "$jobs"
  local t2; t2=$(now)
  # The cell keeps what the table needs and the facts to repeat it; not the run folder.
  cp "$cell/eval/results.md" "$cell/results.md"
  cp "$cell/eval/results.csv" "$cell/results.csv"
  cp "$run/loss.csv" "$cell/loss.csv"
  [ -f "$run/timing.csv" ] && cp "$run/timing.csv" "$cell/timing.csv"
  cp "$run/train_config.json" "$cell/train_config.json"
  cp "$run/provenance.json" "$cell/train_provenance.json"
  python3 - "$cell/cell.json" <<PY
import json, sys, platform, os, subprocess
def cpuinfo(key):
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith(key): return line.split(":", 1)[1].strip()
    except Exception: pass
    return ""
def cpu_model(): return cpuinfo("model name") or platform.machine()
def cpu_flags(): return cpuinfo("flags").split()
def sec(p):
    try: return int(open(p).read())
    except Exception: return None
# The commit is the binary's (its build's git describe, "dq X.Y.Z (<describe>)"), not the checkout's
# HEAD, which may have moved on while a cell ran or may not be the tree the binary was built from.
binary = subprocess.run(["$DQ", "--version"], capture_output=True, text=True).stdout.strip().splitlines()[:1]
describe = binary[0].rsplit("(", 1)[-1].rstrip(")") if binary and "(" in binary[0] else ""
dirty = describe.endswith("-dirty")
rev = describe[:-len("-dirty")] if dirty else describe
commit = subprocess.run(["git", "rev-parse", "--verify", "-q", rev + "^{commit}"], capture_output=True, text=True).stdout.strip() or rev or None
cell = {"task": "$t", "scheme": "$s", "operator": "$operator", "name": "$name", "trials": $trials, "eval_seed_start": $seed_start,
        "demo_seeds": "0-49", "quantizer_seed": 0, "train_seed": json.load(open("$run/train_config.json"))["config"]["train"]["seed"], "config": "sim",
        "overrides": "${seed_sets[*]:-} ${sets[*]:-}".split(), "commit": commit,
        "binary_sha256": __import__("hashlib").sha256(open(__import__("shutil").which("$DQ") or "$DQ", "rb").read()).hexdigest(), "tree_dirty": dirty, "dq_version": binary[0] if binary else None,
        "seconds": {"collect": sec("$d/collect_seconds"), "quantize": sec("$d/quantize_seconds"),
                    "train": $((t1 - t0)), "evaluate": $((t2 - t1))},
        "machine": {"host": platform.node(), "cpus": os.cpu_count(), "cpu": cpu_model(), "avx512": "avx512f" in cpu_flags(),
                    "threads": os.environ.get("DQ_THREADS") or "all cores"},
        "command": "scripts/table1.sh --task $t --scheme $s" + (" --operator $operator" if "$operator" != "scripted" else "")
                   + (" --train-seed $ts" if "$ts" else "") + (" --seed-start $seed_start --trials $trials" if $seed_start != 100000 or $trials != 20 else "")}
json.dump(cell, open(sys.argv[1], "w"), indent=2)
PY
  echo "== [$t/$s] $(sed -n 5p "$cell/results.md")"
}

if [ "$all" = 1 ]; then
  # Issue 28's protocol: test placements only, seed by seed.
  seed_start=300000 trials=50
  for ts in 233 234 235; do
    for t in pick_place open_jar; do
      for s in code raw separate classify code_vq; do run_cell "$t" "$s" "$ts"; done
    done
    if [ "$ts" = 233 ]; then
      for t in open_oven pour toast_bread; do
        for s in code raw separate; do run_cell "$t" "$s" "$ts"; done
      done
    fi
  done
else
  [ -n "$task" ] && [ -n "$scheme" ] || { echo "table1: error: --task and --scheme (or --all / --assemble) are required" >&2; exit 2; }
  run_cell "$task" "$scheme"
fi
