task: pick_place
trials: 20
seed_start: 100000     # placements never seen in the demonstrations (seeds 0-49)
phases: [grasp, place]
max_steps: 300
policies:
  - {name: "RISE-S", ckpt: out/table1/pick_place/runs/separate}
