#!/bin/bash
# A/B: base (bd384ee) and new binaries alternating, 3 rounds; JSON per run; top 3 other processes logged.
OUT=/work/val/ab; mkdir -p $OUT
F='GemmPeak|TrainSim|TrainSmall|TrainDefault|InferSim|InferSmall/0|InferDefault/0'
for r in 1 2 3; do
  for which in base new; do
    /tmp/pause.sh STOP 2>/dev/null
    if [ $which = base ]; then B=/work/base-bin/dq_bench_policy; else B=/work/main/build/bench/dq_bench_policy; fi
    top -bn1 -w 150 | sed -n 8,10p >> $OUT/top.log
    DQ_THREADS=2 $B --benchmark_filter="$F" --benchmark_format=json > $OUT/${which}_$r.json 2>/dev/null
  done
done
for r in 1 2; do
  for which in base new; do
    /tmp/pause.sh STOP 2>/dev/null
    if [ $which = base ]; then B=/work/base-bin/dq_bench_policy; else B=/work/main/build/bench/dq_bench_policy; fi
    DQ_THREADS=1 $B --benchmark_filter='TrainSim' --benchmark_format=json > $OUT/${which}_1t_$r.json 2>/dev/null
  done
done
echo done > $OUT/done
