#!/bin/bash
# One epoch of the sim recipe (217 steps of 32) on the 50-demo pick_place dataset, base and new
# binaries, on an otherwise idle machine: start-up time (to the first step) and steps/s.
OUT=${OUT:-/work/val/e2e}; mkdir -p $OUT
for which in base new; do
  /tmp/pause.sh STOP 2>/dev/null
  if [ $which = base ]; then DQ=/work/base-bin/dq; else DQ=/work/main/build/cli/dq; fi
  rm -rf $OUT/run_$which
  t0=$(date +%s.%N)
  DQ_PROGRESS_INTERVAL=1 DQ_THREADS=2 $DQ train --data /work/val/data --quant /work/val/quant --hand code --config sim \
     --out $OUT/run_$which --set train.epochs=1 2>&1 | while IFS= read -r l; do echo "$(echo "$(date +%s.%N) - $t0" | bc) $l"; done > $OUT/$which.log
done
# 2 ranks x 1 thread (new binary)
/tmp/pause.sh STOP 2>/dev/null
rm -rf $OUT/run_mpi2
t0=$(date +%s.%N)
OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl_vader_single_copy_mechanism=none DQ_PROGRESS_INTERVAL=1 DQ_THREADS=1 \
  mpirun -np 2 --oversubscribe /work/main/build/cli/dq train --data /work/val/data --quant /work/val/quant --hand code --config sim \
  --out $OUT/run_mpi2 --set train.epochs=1 2>&1 | while IFS= read -r l; do echo "$(echo "$(date +%s.%N) - $t0" | bc) $l"; done > $OUT/mpi2.log
echo done > $OUT/done
/tmp/pause.sh CONT 2>/dev/null
