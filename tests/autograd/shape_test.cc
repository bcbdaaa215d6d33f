// Finite-difference gradient tests of the shape, indexing and reduction ops.
#include <gtest/gtest.h>

#include "tests/autograd/gradcheck_util.h"

namespace dq::ag {
namespace {
using testing::rand_t;
using V = std::vector<VarD>;

TEST(Shape, Reshape) {
  EXPECT_GRAD_OK([](const V& v) { return reshape(v[0], Shape{3, -1}); }, {rand_t({2, 6}, 1)});
  EXPECT_THROW(reshape(VarD(TensorD::zeros({2, 3})), Shape{4, 2}), Error);
}

TEST(Shape, Concat) {
  EXPECT_GRAD_OK([](const V& v) { return concat(std::vector<VarD>{v[0], v[1], v[2]}, 1); },
                 {rand_t({2, 1, 3}, 1), rand_t({2, 2, 3}, 2), rand_t({2, 3, 3}, 3)});
  EXPECT_GRAD_OK([](const V& v) { return concat(std::vector<VarD>{v[0], v[1]}, -1); },
                 {rand_t({2, 2}, 1), rand_t({2, 3}, 2)});
  auto c = concat(std::vector<VarD>{VarD(TensorD::from({1, 2}, {1, 2})), VarD(TensorD::from({1, 1}, {3}))}, 1);
  EXPECT_EQ(c.value().vec(), (std::vector<double>{1, 2, 3}));
}

TEST(Shape, Slice) {
  EXPECT_GRAD_OK([](const V& v) { return slice(v[0], 1, 1, 3); }, {rand_t({2, 4, 3}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return slice(v[0], -1, -2, 3); }, {rand_t({2, 3}, 1)});
  EXPECT_THROW(slice(VarD(TensorD::zeros({2, 3})), 1, 2, 5), Error);
}

TEST(Shape, TransposeAndPermute) {
  EXPECT_GRAD_OK([](const V& v) { return transpose(v[0], 0, 2); }, {rand_t({2, 3, 4}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return permute(v[0], {2, 0, 3, 1}); }, {rand_t({2, 3, 4, 2}, 1)});
  auto t = transpose(VarD(TensorD::from({2, 3}, {1, 2, 3, 4, 5, 6})), 0, 1).value();
  EXPECT_EQ(t.shape(), (Shape{3, 2}));
  EXPECT_EQ(t.vec(), (std::vector<double>{1, 4, 2, 5, 3, 6}));
  EXPECT_THROW(permute(VarD(TensorD::zeros({2, 3})), {0, 0}), Error);
}

TEST(Indexing, Gather) {
  IndexTensor idx = IndexTensor::from({5}, {2, 0, 2, 1, 3});
  EXPECT_GRAD_OK([idx](const V& v) { return gather(v[0], 1, idx); }, {rand_t({2, 4, 3}, 1)});
  EXPECT_GRAD_OK([idx](const V& v) { return gather(v[0], 0, idx); }, {rand_t({4, 2}, 1)});
  EXPECT_THROW(gather(VarD(TensorD::zeros({3, 2})), 0, IndexTensor::from({1}, {3})), Error);
}

TEST(Indexing, ScatterAdd) {
  IndexTensor idx = IndexTensor::from({4}, {1, 0, 1, 3});
  EXPECT_GRAD_OK([idx](const V& v) { return scatter_add(v[0], 0, idx, 5); }, {rand_t({4, 3}, 1)});
  EXPECT_GRAD_OK([idx](const V& v) { return scatter_add(v[0], 1, idx, 4); }, {rand_t({2, 4, 2}, 1)});
  auto s = scatter_add(VarD(TensorD::from({3}, {1, 2, 4})), 0, IndexTensor::from({3}, {1, 1, 0}), 2).value();
  EXPECT_EQ(s.vec(), (std::vector<double>{4, 3}));
}

TEST(Indexing, Embedding) {
  IndexTensor idx = IndexTensor::from({2, 3}, {0, 4, 4, 2, 1, 0});
  EXPECT_GRAD_OK([idx](const V& v) { return embedding(v[0], idx); }, {rand_t({5, 3}, 1)});
  EXPECT_EQ(embedding(VarD(TensorD::zeros({5, 3})), idx).shape(), (Shape{2, 3, 3}));
}

TEST(Reduce, Sum) {
  EXPECT_GRAD_OK([](const V& v) { return sum(v[0]); }, {rand_t({3, 4}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return sum(v[0], 1); }, {rand_t({2, 3, 4}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return sum(v[0], -1, true); }, {rand_t({2, 3, 4}, 1)});
}

TEST(Reduce, Mean) {
  EXPECT_GRAD_OK([](const V& v) { return mean(v[0]); }, {rand_t({3, 4}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return mean(v[0], 0); }, {rand_t({2, 3, 4}, 1)});
  EXPECT_NEAR(mean(VarD(TensorD::from({4}, {1, 2, 3, 6}))).item(), 3.0, 1e-15);
}

TEST(Reduce, Max) {
  // Distinct values so the argmax is stable under the finite-difference step.
  EXPECT_GRAD_OK([](const V& v) { return max(v[0]); }, {rand_t({3, 4}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return max(v[0], 1); }, {rand_t({2, 3, 4}, 2)});
  EXPECT_GRAD_OK([](const V& v) { return max(v[0], 0, true); }, {rand_t({3, 2}, 3)});
  EXPECT_EQ(max(VarD(TensorD::from({2, 2}, {1, 5, 7, 2})), 1).value().vec(), (std::vector<double>{5, 7}));
}

}  // namespace
}  // namespace dq::ag
