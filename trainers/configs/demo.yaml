# dq train configuration "demo": a deliberately tiny policy so that the README's main job trains
# all its schemes on sample_data/ in minutes on a laptop-class CPU. Not a model to deploy: use
# `small` or `default` for real work. Pass it as --config trainers/configs/demo.yaml.
preset: small
policy:
  encoder: {init_dim: 16, planes: [16, 32, 64], out_channels: 64, max_tokens: 100}
  transformer: {d_model: 64, heads: 4, encoder_layers: 1, dim_feedforward: 128}
  unet: {down_dims: [64, 128], n_groups: 8, step_embed_dim: 64}
  diffusion: {num_inference_steps: 10}
  classify_hidden: [128]
data:
  voxel_size: 0.01
  horizon: 16
train:
  epochs: 4
  batch_size: 32
  warmup_steps: 20
  save_every: 2
augment:
  enabled: true
