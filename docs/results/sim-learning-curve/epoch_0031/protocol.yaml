task: pick_place
trials: 20
seed_start: 100000
phases: [grasp, place]
max_steps: 300
policies:
  - {name: "epoch_0031", ckpt: out/table1/pick_place/runs/code/checkpoints/epoch_0031}
