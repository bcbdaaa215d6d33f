# dq train configuration "demo": a deliberately tiny policy so that the README's main job trains
# its schemes on sample_data/ in minutes on a 2-core CPU. It shows the pipeline, not a policy
# that works: for that, `--config sim` (trainers/configs/sim.yaml) on 50 demonstrations, or the
# trained policy shipped in sample_data/policies/. It takes the sim recipe's choices (crop above
# the table, x0 prediction, act ensembling) at a fraction of its size and steps.
# Pass it as --config trainers/configs/demo.yaml.
preset: small
policy:
  encoder: {init_dim: 16, planes: [16, 32, 64], out_channels: 64, max_tokens: 100}
  transformer: {d_model: 64, heads: 4, encoder_layers: 1, dim_feedforward: 128}
  unet: {down_dims: [64, 128], n_groups: 8, step_embed_dim: 64}
  diffusion: {num_inference_steps: 10, prediction_type: sample}
  classify_hidden: [128]
data:
  voxel_size: 0.01
  workspace_min: [0.15, -0.45, 0.005]
  horizon: 16
train:
  epochs: 4
  batch_size: 32
  lr: 1.0e-3
  warmup_steps: 20
  save_every: 2
augment:
  enabled: false
deploy:
  ensemble: act
  replan_every: 2
  inference_steps: 0
