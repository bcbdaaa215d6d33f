task: open_oven
trials: 20
seed_start: 100000     # placements never seen in the demonstrations (seeds 0-49)
phases: [hook, open]
max_steps: 300
policies:
  - {name: "DQ-RISE", ckpt: out/table1/open_oven/runs/code}
