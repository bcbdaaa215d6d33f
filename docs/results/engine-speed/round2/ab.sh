#!/bin/bash
# Round 2 A/B: base (bd384ee) and new binaries alternating, 3 rounds, 2 threads; JSON per run in
# this folder. Inference is measured as deploy runs it (Infer*/1: after Policy::prepare_inference()).
# Every other heavy process on the machine is SIGSTOPped before each run (/tmp/pause.sh, ad hoc).
HERE=$(cd "$(dirname "$0")" && pwd)
BASE=${BASE:-/work/base-bin/dq_bench_policy}
NEW=${NEW:-$(cd "$HERE/../../../.." && pwd)/build/bench/dq_bench_policy}
F='GemmPeak|TrainSim|TrainSmall|TrainDefault|InferSim|InferSmall/1|InferDefault/1'
for r in 1 2 3; do
  for which in base new; do
    [ -x /tmp/pause.sh ] && /tmp/pause.sh STOP
    B=$BASE; [ $which = new ] && B=$NEW
    DQ_THREADS=2 $B --benchmark_filter="$F" --benchmark_format=json > "$HERE/${which}_$r.json" 2>/dev/null
  done
done
[ -x /tmp/pause.sh ] && /tmp/pause.sh CONT
python3 "$HERE/../summarize.py" "$HERE"
