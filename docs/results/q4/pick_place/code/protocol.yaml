task: pick_place
trials: 20
seed_start: 100000     # placements never seen in the demonstrations (seeds 0-49)
phases: [grasp, place]
max_steps: 300
policies:
  - {name: "DQ-RISE", ckpt: out/q4/pick_place/runs/code}
