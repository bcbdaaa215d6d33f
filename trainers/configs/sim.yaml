# dq train configuration "sim": the recipe that learns the simulated pick_place task from 50
# scripted demonstrations on a 2-core CPU in well under 45 minutes (docs/results/sim-recipe.md
# has the measurements behind every choice). Use it as --config sim; --set overrides any key.
# It keeps RISE's architecture (sparse ResNet encoder, transformer readout, ConditionalUnet1D,
# DDIM) and changes sizes, the diffusion target, the crop and the run-time settings.
preset: small
policy:
  # 3 stride-2 stages at 1 cm voxels: tokens are 16 cm cells, as RISE's 4 stages at 5 mm.
  # Narrower than `small` (32..256): at ~1,600 voxels per cloud the encoder is not the limit.
  encoder: {init_dim: 32, planes: [32, 64, 128], out_channels: 128, max_tokens: 100}
  transformer: {d_model: 128, heads: 4, encoder_layers: 2, dim_feedforward: 512}
  # Two levels as in RISE (down dims 128/256 = `small`).
  unet: {down_dims: [128, 256], n_groups: 8, step_embed_dim: 64}
  # x0 ("sample") prediction instead of RISE's epsilon: the loss weights the high-noise steps,
  # where the action's dependence on the observation is learned, as much as the low-noise ones.
  # Measured: a policy overfit on 2 demonstrations replays them at 11 mm / 97% codes after
  # 2,000 steps with x0 prediction, 112 mm / 36% with epsilon (tests/deploy/train_replay_test.cc).
  # 10 DDIM steps: more do not reduce the error of a trained policy (measured 2..100 steps).
  diffusion: {num_inference_steps: 10, prediction_type: sample}
  classify_hidden: [256]
data:
  # 1 cm voxels: the toy (4 cm) is still ~45 voxels at 160x120; 5 mm doubles the cost.
  voxel_size: 0.01
  # The crop starts 5 mm above the table top (z = 0): the table is ~90% of the voxels and
  # carries no information for the task; without it the toy is ~3% of the input, not 0.3%.
  workspace_min: [0.15, -0.45, 0.005]
  workspace_max: [0.95, 0.45, 0.55]
  min_depth_m: 0.1
  max_depth_m: 3.0
  stride: 1
  horizon: 16            # 1.6 s at 10 Hz
  action_source: command
  successful_only: true
  val_fraction: 0.1
train:
  epochs: 40             # ~8,700 steps of 32 on 50 demonstrations (~30 min on 2 cores)
  batch_size: 32         # small batches, many steps: the budget is steps, not samples
  lr: 1.0e-3
  betas: [0.95, 0.999]
  weight_decay: 1.0e-6
  warmup_steps: 200
  min_lr: 0.0
  grad_clip: 0.0
  ema: true              # deploy weights are the EMA of the last ~1,000 steps
  ema_decay: 0.999
  save_every: 4          # every checkpoint is deployable: success against training time
  val_every: 1
  seed: 233
augment:
  # Shifts of +-4 cm along the table and turns of +-10 deg about the vertical (cloud and actions
  # together): with 43 training layouts the policy otherwise learns the layouts, not where the
  # toy is (validation loss 0.011 vs 0.0043 with it; 65% -> 70% grasps at 30 epochs). No height
  # or tilt changes: the table does not move. RISE's +-0.2 m / 30 deg suits its 1000 epochs.
  enabled: true
  translation: 0.04
  translation_axes: [1, 1, 0]
  rotation_deg: 10
  rotation_axes: [0, 0, 1]
  jitter_prob: 0.2
  jitter: [0.4, 0.4, 0.2, 0.1]
  norm_margin: 0.05      # the normalisation range widened by the largest shift
deploy:
  # Run-time settings dq deploy / dq eval use for this run unless told otherwise.
  # Temporal ensembling of overlapping chunks (act, k = 0.01) and a re-plan every 2 ticks
  # smooth the sampled chunks: measured 70% vs 20% pick_place success with `new` / every 4
  # (one checkpoint, 10 placements).
  ensemble: act
  replan_every: 2
  inference_steps: 0     # 0 = the trained num_inference_steps
