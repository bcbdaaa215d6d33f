task: pick_place
trials: 20
seed_start: 100000     # the validation placements (the recipe was tuned on them), as the committed learning curve
phases: [grasp, place]
max_steps: 300
policies:
  - {name: "head_epoch_0015", ckpt: /work/val/run_head/checkpoints/epoch_0015}
