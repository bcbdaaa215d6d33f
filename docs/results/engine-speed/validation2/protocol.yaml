# Issue 27's check: the Table I pick_place DQ-RISE cell (seed 233, test-protocol dataset, binary
# 0d01766) at its epoch-16 and final checkpoints on the validation placements of the learning curve.
task: pick_place
trials: 20
seed_start: 100000
phases: [grasp, place]
max_steps: 300
policies:
  - {name: "DQ-RISE epoch 16", ckpt: /work/t1/work/pick_place/runs/code-seed_233/checkpoints/epoch_0015}
  - {name: "DQ-RISE epoch 40", ckpt: /work/t1/work/pick_place/runs/code-seed_233/checkpoints/epoch_0039}
