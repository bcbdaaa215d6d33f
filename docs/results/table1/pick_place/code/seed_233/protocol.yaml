task: pick_place
trials: 50
seed_start: 300000     # placements never seen in the demonstrations (seeds 0-49); 100000-: validation, 300000-: test
phases: [grasp, place]
max_steps: 300
policies:
  - {name: "DQ-RISE", ckpt: /work/t1/work/pick_place/runs/code-seed_233}
