// The policy's input/output contract (policy/codec.h): the sizes per scheme, the point
// features against ImageNet's published constants, actions against hand-computed values, and
// decode(encode(a)) = a for every scheme through a Prediction shaped as the network's.
#include "policy/codec.h"

#include <gtest/gtest.h>

#include <array>
#include <vector>

#include <Eigen/Geometry>

#include "core/error.h"
#include "core/geometry.h"
#include "core/rng.h"
#include "quant/reindex.h"

namespace dq::policy {
namespace {

Normalization test_norm(int num_codes = 7) {
  Normalization n;
  n.xyz_min = {0.0, 0.0, 0.0};
  n.xyz_max = {1.0, 2.0, 4.0};
  n.hand_min = Eigen::VectorXd::Zero(6);
  n.hand_max.resize(6);
  n.hand_max << 0.63, 1.57, 1.57, 1.57, 1.57, 1.5707963;
  n.num_codes = num_codes;
  return n;
}

TEST(Codec, SizesPerScheme) {
  EXPECT_EQ(action_dim(HandScheme::kRaw, kHandDim), 15);
  EXPECT_EQ(action_dim(HandScheme::kSeparate, kHandDim), 15);
  EXPECT_EQ(action_dim(HandScheme::kCode, kHandDim), 10);
  EXPECT_EQ(action_dim(HandScheme::kClassify, kHandDim), 9);
  EXPECT_EQ(decoded_dim(HandScheme::kClassify, 16, kHandDim), 25);
  EXPECT_EQ(decoded_dim(HandScheme::kCode, 16, kHandDim), 10);
  EXPECT_EQ(hand_target_dim(HandScheme::kSeparate, kHandDim), 6);
  // A gripper (1-D hand action): raw and separate carry its width; the code schemes do not use it.
  EXPECT_EQ(action_dim(HandScheme::kRaw, 1), 10);
  EXPECT_EQ(decoded_dim(HandScheme::kSeparate, 0, 1), 10);
  EXPECT_EQ(action_dim(HandScheme::kCode, 1), 10);
  EXPECT_TRUE(uses_codes(HandScheme::kCode));
  EXPECT_TRUE(uses_codes(HandScheme::kClassify));
  EXPECT_FALSE(uses_codes(HandScheme::kRaw));
  EXPECT_EQ(PolicyConfig{}.arm_dim, kArmDim);
  EXPECT_EQ(PolicyConfig{}.hand_dim, kHandDim);
}

TEST(Codec, PointFeaturesAreXyzAndImageNetNormalisedColour) {
  // torchvision's ImageNet mean (0.485, 0.456, 0.406) and std (0.229, 0.224, 0.225).
  const float xyz[6] = {0.1f, -0.2f, 0.3f, 1, 2, 3};
  const float rgb[6] = {0.485f, 0.456f + 0.224f, 0.406f - 2 * 0.225f, 0, 1, 0.5f};
  float f[12];
  point_features(xyz, rgb, 2, f);
  const float want[12] = {0.1f, -0.2f, 0.3f, 0.0f, 1.0f, -2.0f,
                          1, 2, 3, -0.485f / 0.229f, (1 - 0.456f) / 0.224f, (0.5f - 0.406f) / 0.225f};
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(f[i], want[i], 1e-5) << i;
}

TEST(Codec, EncodesAgainstHandComputedValues) {
  const Normalization n = test_norm();
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  const double hand[6] = {0.315, 0.0, 1.57, 0.785, 1.57, 0.0};
  float a[15];
  EXPECT_TRUE(encode_action({0.5, 2.0, 1.0}, R, hand, 0, n, HandScheme::kRaw, a));
  const float want[15] = {0, 1, -0.5, 1, 0, 0, 0, 1, 0, 0, -1, 1, 0, 1, -1};
  for (int i = 0; i < 15; ++i) EXPECT_NEAR(a[i], want[i], 1e-6) << i;
  float c[10];
  EXPECT_TRUE(encode_action({0.5, 2.0, 1.0}, R, hand, 3, n, HandScheme::kCode, c));
  EXPECT_NEAR(c[9], 0.0, 1e-7);  // index 3 of 7: the middle of [-1, 1]
  EXPECT_TRUE(encode_action({0.5, 2.0, 1.0}, R, hand, 6, n, HandScheme::kCode, c));
  EXPECT_NEAR(c[9], 1.0, 1e-7);
  EXPECT_FALSE(encode_action({1.5, 2.0, 1.0}, R, hand, 0, n, HandScheme::kRaw, a));  // x beyond the range
}

TEST(Codec, DecodeInvertsEncodeForEveryScheme) {
  const int H = 5, K = 7;
  const Normalization n = test_norm(K);
  Rng rng(3);
  for (HandScheme s : {HandScheme::kRaw, HandScheme::kSeparate, HandScheme::kCode, HandScheme::kClassify}) {
    std::vector<Eigen::Vector3d> pos;
    std::vector<Eigen::Matrix3d> rot;
    std::vector<std::array<double, 6>> hand;
    std::vector<int> code;
    std::vector<float> arm, hnd;
    for (int h = 0; h < H; ++h) {
      pos.push_back({rng.uniform(0, 1), rng.uniform(0, 2), rng.uniform(0, 4)});
      rot.push_back(Eigen::AngleAxisd(rng.uniform(-3, 3), Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), 1).normalized())
                        .toRotationMatrix());
      std::array<double, 6> j;
      for (int k = 0; k < 6; ++k) j[k] = rng.uniform(0, n.hand_max[k]);
      hand.push_back(j);
      code.push_back(static_cast<int>(rng.uniform(0, K - 0.01)));
      std::vector<float> a(action_dim(s, kHandDim));
      ASSERT_TRUE(encode_action(pos[h], rot[h], hand[h].data(), code[h], n, s, a.data()));
      arm.insert(arm.end(), a.begin(), a.begin() + kArmDim);
      if (s == HandScheme::kClassify)  // the network's class probabilities: one-hot here
        for (int k = 0; k < K; ++k) hnd.push_back(k == code[h] ? 1.0f : 0.0f);
      else
        hnd.insert(hnd.end(), a.begin() + kArmDim, a.end());
    }
    Prediction p;
    p.arm = Tensor::from(Shape{1, H, kArmDim}, arm);
    const int hd = s == HandScheme::kClassify ? K : hand_target_dim(s, kHandDim);
    p.hand = Tensor::from(Shape{1, H, hd}, hnd);
    const int D = decoded_dim(s, K, kHandDim);
    std::vector<double> out(static_cast<size_t>(H) * D);
    decode_prediction(p, n, s, K, H, out.data());
    for (int h = 0; h < H; ++h) {
      const double* o = &out[static_cast<size_t>(h) * D];
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(o[k], pos[h][k], 1e-6 * 4) << policy::hand_scheme_name(s);
      EXPECT_LT((geom::sixd_to_matrix(o + 3) - rot[h]).norm(), 1e-5) << policy::hand_scheme_name(s);
      if (s == HandScheme::kRaw || s == HandScheme::kSeparate)
        for (int k = 0; k < 6; ++k) EXPECT_NEAR(o[kArmDim + k], hand[h][k], 1e-6);
      if (s == HandScheme::kCode) EXPECT_EQ(quant::scaled_to_index(o[kArmDim], K), code[h]);
      if (s == HandScheme::kClassify)
        for (int k = 0; k < K; ++k) EXPECT_EQ(o[kArmDim + k], k == code[h] ? 1.0 : 0.0);
    }
  }
}

TEST(Codec, GripperWidthEncodesAndDecodes) {
  // A gripper dataset's normalisation has one hand value: the width, 0 .. 0.095 m.
  Normalization n = test_norm();
  n.hand_min = Eigen::VectorXd::Constant(1, 0.0);
  n.hand_max = Eigen::VectorXd::Constant(1, 0.095);
  const double width = 0.0712;  // (0.0712 / 0.095) * 2 - 1 = 0.498947...
  float a[10];
  ASSERT_TRUE(encode_action({0.5, 2.0, 1.0}, Eigen::Matrix3d::Identity(), &width, 0, n, HandScheme::kRaw, a));
  EXPECT_NEAR(a[9], 0.0712 / 0.095 * 2 - 1, 1e-6);
  Prediction p;
  p.arm = Tensor::from(Shape{1, 1, kArmDim}, std::vector<float>(a, a + kArmDim));
  p.hand = Tensor::from(Shape{1, 1, 1}, std::vector<float>{a[9]});
  double out[10];
  decode_prediction(p, n, HandScheme::kRaw, 0, 1, out);
  EXPECT_NEAR(out[kArmDim], width, 1e-7);
  EXPECT_EQ(Normalization::from_json(n.to_json(), "run.json").hand_dim(), 1);
}

TEST(Codec, NormalizationJsonRoundTripAndErrors) {
  const Normalization n = test_norm();
  const Normalization m = Normalization::from_json(n.to_json(), "run.json");
  EXPECT_EQ(m.xyz_max, n.xyz_max);
  EXPECT_EQ(m.hand_max, n.hand_max);
  EXPECT_EQ(m.num_codes, n.num_codes);
  nlohmann::json j = n.to_json();
  j["hand_min"] = std::vector<double>{0, 0};  // hand_max has 6
  try {
    Normalization::from_json(j, "run.json");
    FAIL() << "wrong sizes accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "run.json");
    EXPECT_NE(std::string(e.what()).find("wrong sizes"), std::string::npos);
  }
  j.erase("hand_min");
  EXPECT_THROW(Normalization::from_json(j, "run.json"), Error);
}

}  // namespace
}  // namespace dq::policy
