# dq train configuration "default": the RISE sizes and hyperparameters.
# Every key can be overridden with --set section.key=value; the resolved configuration is saved
# in the run folder (train_config.json).
preset: default          # policy sizes (policy/policy.h): small | default
policy: {}               # overrides of policy.json fields, e.g. {transformer: {dropout: 0.0}}
data:
  voxel_size: 0.005      # m
  workspace_min: [0.15, -0.45, -0.02]   # crop box in the robot base frame (m): the sim table area
  workspace_max: [0.95, 0.45, 0.55]
  min_depth_m: 0.1
  max_depth_m: 3.0
  stride: 1              # use every stride-th depth pixel
  horizon: 20            # actions per chunk
  action_source: command # command (recorded action_tcp) | state (next frames' measured tcp, as RISE)
  successful_only: true  # train on episodes marked success only
  val_fraction: 0.1      # held-out episodes when no --split is given
train:
  epochs: 1000
  batch_size: 240
  lr: 3.0e-4
  betas: [0.95, 0.999]
  weight_decay: 1.0e-6
  warmup_steps: 2000     # linear warm-up, per batch, then cosine decay
  min_lr: 0.0
  grad_clip: 0.0         # max global gradient norm; 0 = off
  ema: false
  ema_decay: 0.999
  save_every: 50         # epochs between checkpoints
  val_every: 1           # epochs between validation losses
  seed: 233
augment:
  enabled: true
  translation: 0.2       # m, uniform per axis
  rotation_deg: 30       # uniform per axis, about the cloud centroid
  translation_axes: [1, 1, 1]   # per-axis factors (x, y, z) of the translation range
  rotation_axes: [1, 1, 1]      # per-axis factors of the rotation range (about x, y, z)
  jitter_prob: 0.2
  jitter: [0.4, 0.4, 0.2, 0.1]   # brightness, contrast, saturation, hue
  norm_margin: 0.2       # m added to the translation normalisation range when augmenting
deploy:                  # run-time settings dq deploy / dq eval use for this run unless told otherwise
  ensemble: new          # temporal ensembling: new | old | avg | act | hato
  replan_every: 4        # run the policy every N control ticks
  inference_steps: 0     # DDIM steps; 0 = the trained num_inference_steps
