// dq/autograd: the engine's op table — the name each op records on its tape node (NodeT::op),
// in one X-macro list (as ggml keeps its op table). Every op of ops.h that records a node is
// here; composite ops (transpose -> permute, embedding -> gather, operators) record the ops
// they are made of. The gradient tests iterate this table: tests/autograd fails when a listed
// op has not passed a finite-difference check (grad_check) or when the sources record an op
// name missing from the table, so a new op cannot arrive without its gradient test.
#pragma once
#include <string_view>

#define DQ_AUTOGRAD_OPS(X)                                                                               \
  /* elementwise */                                                                                      \
  X("add") X("sub") X("mul") X("div") X("add_scalar") X("mul_scalar") X("neg") X("square") X("sqrt")     \
  X("exp") X("log") X("abs")                                                                             \
  /* activations */                                                                                      \
  X("relu") X("gelu") X("mish") X("silu") X("sigmoid") X("tanh") X("softmax") X("log_softmax")          \
  /* losses */                                                                                           \
  X("cross_entropy") X("mse_loss") X("l1_loss")                                                          \
  /* linear algebra, normalisation, convolution, attention */                                           \
  X("matmul") X("linear") X("layer_norm") X("group_norm") X("batch_norm(train)") X("batch_norm(eval)")   \
  X("dropout") X("conv1d") X("conv_transpose1d") X("attention")                                          \
  /* shape and indexing */                                                                               \
  X("reshape") X("concat") X("slice") X("permute") X("gather") X("scatter_add")                          \
  /* gradient routing and reductions */                                                                  \
  X("straight_through") X("sum") X("mean") X("max")

namespace dq::ag {

#define DQ_AUTOGRAD_OP_NAME(name) name,
inline constexpr const char* kOpNames[] = {DQ_AUTOGRAD_OPS(DQ_AUTOGRAD_OP_NAME)};
#undef DQ_AUTOGRAD_OP_NAME

inline bool is_listed_op(std::string_view name) {
  for (const char* n : kOpNames)
    if (name == n) return true;
  return false;
}

}  // namespace dq::ag
