#!/usr/bin/env bash
# Success against training time: every checkpoint of a run (RUN/checkpoints/epoch_N, each
# deployable with the EMA weights of that epoch) evaluated over the same unseen placements.
#
# Usage: scripts/learning_curve.sh RUN --task T --out DIR [--trials 20] [--seed-start 100000] [--jobs 2]
# Writes DIR/epoch_N/ (dq eval folders) and DIR/learning-curve.md: per checkpoint the epoch,
# the optimiser steps, the training wall time at that epoch (RUN/timing.csv, else the
# checkpoint's time stamp against the run's start, which includes building the cloud caches)
# and the success of every phase with 95% Wilson intervals. Rerunning skips the checkpoints already evaluated. Env DQ (build/cli/dq).
set -euo pipefail
cd "$(dirname "$0")/.."
DQ="${DQ:-build/cli/dq}"
run="" task="" out="" trials=20 seed_start=100000 jobs=2
while [ $# -gt 0 ]; do
  case "$1" in
    --task) task="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --trials) trials="$2"; shift 2 ;;
    --seed-start) seed_start="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    -*) echo "learning_curve: error: unknown option '$1' (see --help)" >&2; exit 2 ;;
    *) run="$1"; shift ;;
  esac
done
[ -n "$run" ] && [ -n "$task" ] && [ -n "$out" ] || { echo "learning_curve: error: RUN, --task and --out are required" >&2; exit 2; }
[ -d "$run/checkpoints" ] || { echo "learning_curve: error: $run/checkpoints: not a dq train run" >&2; exit 1; }
case "$task" in
  pick_place) phases="[grasp, place]" ;;
  open_jar | open_oven) phases="[hook, open]" ;;
  pour) phases="[grasp, pour]" ;;
  toast_bread) phases="[grasp, insert, press]" ;;
  *) echo "learning_curve: error: unknown task '$task'" >&2; exit 2 ;;
esac
mkdir -p "$out"
for ck in "$run"/checkpoints/epoch_*; do
  [ -f "$ck/run.json" ] || continue
  name=$(basename "$ck")
  if [ -f "$out/$name/results.csv" ]; then continue; fi
  mkdir -p "$out/$name"
  cat > "$out/$name/protocol.yaml" <<YAML
task: $task
trials: $trials
seed_start: $seed_start
phases: $phases
max_steps: 300
policies:
  - {name: "$name", ckpt: $ck}
YAML
  echo "== $name"
  "$DQ" --quiet eval "$out/$name/protocol.yaml" --out "$out/$name" --jobs "$jobs"
done
python3 - "$run" "$out" <<'PY'
import csv, glob, json, math, os, sys
run, out = sys.argv[1], sys.argv[2]
def wilson(k, n, z=1.959963984540054):
    p = k / n; d = 1 + z * z / n; c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0, c - h), min(1, c + h)
secs = {}
if os.path.exists(os.path.join(run, "timing.csv")):
    for r in csv.DictReader(open(os.path.join(run, "timing.csv"))): secs[int(r["epoch"])] = (int(r["step"]), float(r["seconds"]))
steps = {}
if os.path.exists(os.path.join(run, "loss.csv")):
    for r in csv.DictReader(open(os.path.join(run, "loss.csv"))): steps[int(r["epoch"])] = int(r["step"])
t0 = os.path.getmtime(os.path.join(run, "train_config.json"))
rows = []
for d in sorted(glob.glob(os.path.join(out, "epoch_*"))):
    ep = int(os.path.basename(d).split("_")[1])
    trials = glob.glob(os.path.join(d, "trials", "*", "trial_*.json"))
    if not trials: continue
    phases = {}
    for t in trials:
        for ph in json.load(open(t))["phases"]:
            phases.setdefault(ph["phase"], 0); phases[ph["phase"]] += ph["success"]
    step, s = secs.get(ep, (steps.get(ep), os.path.getmtime(os.path.join(run, "checkpoints", os.path.basename(d), "run.json")) - t0))
    rows.append((ep, step, s, len(trials), phases))
names = list(rows[0][4]) if rows else []
lines = [f"# Learning curve of {run}", "", "Every checkpoint evaluated over the same placements "
         f"(`scripts/learning_curve.sh`). Training time: wall clock at the end of the epoch.", "",
         "| epoch | steps | training time | " + " | ".join(names) + " |", "|---|---|---|" + "---|" * len(names)]
for ep, step, s, n, ph in rows:
    cells = []
    for k in names:
        lo, hi = wilson(ph[k], n)
        cells.append(f"{100 * ph[k] / n:.0f}% ({ph[k]}/{n}) [{100 * lo:.0f}–{100 * hi:.0f}%]")
    lines.append(f"| {ep + 1} | {step if step is not None else ''} | {s / 60:.1f} min | " + " | ".join(cells) + " |")
open(os.path.join(out, "learning-curve.md"), "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
