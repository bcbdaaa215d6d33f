add_library(dq_policy
  diffusion.cc
  sparse.cc
  internal/sparse_conv.cc
  internal/sparse_norm.cc
  encoder.cc
  transformer.cc
  unet1d.cc
  sample_streams.cc
  policy.cc
  codec.cc
  run_manifest.cc)
target_include_directories(dq_policy PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_policy PUBLIC dq_core dq_tensor dq_autograd dq_nn dq_optim dq_quant dq_episode dq_perception)
