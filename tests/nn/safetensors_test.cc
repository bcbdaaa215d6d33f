// safetensors reader/writer: exact bytes of a small file (checked by hand against the
// format spec), round trips, damaged files, and module checkpoints with mismatch reports.
#include <gtest/gtest.h>

#include <cmath>

#include <cstring>

#include "core/error.h"
#include "core/fs.h"
#include "data_formats/safetensors.h"
#include "nn/checkpoint.h"
#include "nn/layers.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

TEST(Safetensors, ExactBytes) {
  safetensors::File f;
  float v[2] = {1.0f, -2.0f};
  f.tensors["a"] = safetensors::from_floats(v, {2});
  std::string b = safetensors::serialize(f);
  std::string header = R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";  // 54 chars
  ASSERT_EQ(header.size(), 54u);
  header += "  ";  // padded with spaces to 56, a multiple of 8
  std::string expect(8, '\0');
  expect[0] = 56;
  expect += header;
  expect += std::string("\x00\x00\x80\x3f\x00\x00\x00\xc0", 8);  // 1.0f, -2.0f little-endian
  EXPECT_EQ(b, expect);
}

TEST(Safetensors, RoundTripWithMetadataAndDtypes) {
  safetensors::File f;
  f.metadata["format"] = "pt";
  float v[6] = {1, 2, 3, 4, 5, 6};
  f.tensors["w"] = safetensors::from_floats(v, {2, 3});
  safetensors::Entry e;
  e.dtype = "I64";
  e.shape = {2};
  int64_t iv[2] = {7, -8};
  e.data.assign(reinterpret_cast<char*>(iv), 16);
  f.tensors["idx"] = e;
  auto g = safetensors::parse(safetensors::serialize(f), "mem");
  EXPECT_EQ(g.metadata.at("format"), "pt");
  EXPECT_EQ(g.tensors.at("w").shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(safetensors::to_floats(g.tensors.at("w"), "w"), std::vector<float>(v, v + 6));
  EXPECT_EQ(g.tensors.at("idx").data, e.data);
}

TEST(Safetensors, RejectsDamagedFiles) {
  safetensors::File f;
  float v[2] = {1, 2};
  f.tensors["a"] = safetensors::from_floats(v, {2});
  std::string good = safetensors::serialize(f);
  EXPECT_THROW(safetensors::parse(good.substr(0, 5), "x"), Error);            // no length
  EXPECT_THROW(safetensors::parse(good.substr(0, 30), "x"), Error);           // header cut
  EXPECT_THROW(safetensors::parse(good.substr(0, good.size() - 4), "x"), Error);  // data cut
  std::string bad = good;
  bad[9] = '[';  // not an object
  EXPECT_THROW(safetensors::parse(bad, "x"), Error);
  std::string wrong = good;
  auto pos = wrong.find("[2]");
  wrong.replace(pos, 3, "[3]");  // shape does not match the bytes
  try {
    safetensors::parse(wrong, "file.safetensors");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "file.safetensors");
    EXPECT_NE(std::string(e.what()).find("'a'"), std::string::npos) << e.what();
  }
}

// A shape whose element count overflows 64 bits (2^32 x 2^32 x 4 floats wraps to 0 bytes, and so
// matched empty data_offsets): refused naming the tensor; a zero dimension is still an empty tensor.
TEST(Safetensors, AShapeWhoseCountOverflowsIsRefused) {
  const auto file = [](const std::string& shape) {
    const std::string h = R"({"a": {"dtype": "F32", "shape": )" + shape + R"(, "data_offsets": [0, 0]}})";
    std::string len(8, '\0');
    for (int i = 0; i < 8; ++i) len[i] = static_cast<char>((h.size() >> (8 * i)) & 0xff);
    return len + h;
  };
  for (const std::string shape : {"[4294967296, 4294967296, 4]", "[4611686018427387904, 4]", "[9223372036854775807, 2]"}) {
    try {
      safetensors::parse(file(shape), "hostile.safetensors");
      FAIL() << shape << ": accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.where(), "hostile.safetensors");
      EXPECT_NE(std::string(e.what()).find("'a'"), std::string::npos) << e.what();
    }
  }
  const auto f = safetensors::parse(file("[0, 4294967296, 4294967296]"), "ok.safetensors");
  EXPECT_EQ(f.tensors.at("a").numel(), 0);
  // The zero last: the other dimensions' product overflows int64 (undefined; tests/fuzz/safetensors).
  const auto g = safetensors::parse(file("[4611686018427387904, 4, 0]"), "ok.safetensors");
  EXPECT_EQ(g.tensors.at("a").numel(), 0);
  EXPECT_TRUE(safetensors::to_floats(g.tensors.at("a"), "a").empty());  // memcpy from null was undefined
}

// Found by the safetensors fuzz harness (tests/fuzz/corpus/safetensors/crash_float_dimension): a
// dimension or offset written as a float was converted by nlohmann: 2.5 read as 2 (accepted), and
// 4.6e19 (beyond int64) an undefined conversion. Both refused naming the tensor.
TEST(Safetensors, ADimensionOrOffsetThatIsNotAWholeNumberIsRefused) {
  const auto file = [](const std::string& entry, const std::string& data) {
    const std::string h = R"({"a": )" + entry + "}";
    std::string len(8, '\0');
    for (int i = 0; i < 8; ++i) len[i] = static_cast<char>((h.size() >> (8 * i)) & 0xff);
    return len + h + data;
  };
  const std::string eight(8, '\0');
  for (const std::string entry : {R"({"dtype": "F32", "shape": [2.5], "data_offsets": [0, 8]})",
                                  R"({"dtype": "F32", "shape": [46112686018427387904, 4], "data_offsets": [0, 0]})",
                                  R"({"dtype": "F32", "shape": [2], "data_offsets": [0, 8.0]})",
                                  R"({"dtype": "F32", "shape": [2], "data_offsets": [-0.5, 8]})"}) {
    try {
      safetensors::parse(file(entry, eight), "hostile.safetensors");
      ADD_FAILURE() << entry << ": accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("whole numbers"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("'a'"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(safetensors::parse(file(R"({"dtype": "F32", "shape": [2], "data_offsets": [0, 8]})", eight), "ok").tensors.at("a").numel(), 2);
}

TEST(Checkpoint, SaveLoadRoundTripAndMismatchReport) {
  testing::TempDir dir("dq-ckpt");
  std::string path = (dir / "m.safetensors").string();
  Rng r1(1), r2(2);
  nn::MLP a({3, 8, 2}, nn::Activation::kRelu, r1);
  nn::MLP b({3, 8, 2}, nn::Activation::kRelu, r2);
  nn::save_safetensors(a, path, {{"note", "x"}});
  auto meta = nn::load_safetensors(b, path);
  EXPECT_EQ(meta.at("note"), "x");
  auto pa = a.named_parameters(), pb = b.named_parameters();
  for (size_t i = 0; i < pa.size(); ++i) EXPECT_EQ(pa[i].second.value().vec(), pb[i].second.value().vec());

  nn::BatchNorm bn(4);
  bn.running_mean.fill(3.0f);
  nn::save_safetensors(bn, path);
  nn::BatchNorm bn2(4);
  nn::load_safetensors(bn2, path);
  EXPECT_EQ(bn2.running_mean[2], 3.0f);

  Rng r3(3);
  nn::MLP c({3, 16, 2}, nn::Activation::kRelu, r3);  // different hidden size
  nn::save_safetensors(a, path);
  try {
    nn::load_safetensors(c, path);
    FAIL() << "mismatch not reported";
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("'layers.0.weight' has shape [8, 3], expected [16, 3]"), std::string::npos) << m;
    EXPECT_NE(m.find("'layers.1.weight' has shape [2, 8], expected [2, 16]"), std::string::npos) << m;
  }
  nn::Linear lin(3, 8, r3);
  try {
    nn::load_safetensors(lin, path);
    FAIL();
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("missing 'weight'"), std::string::npos) << m;
    EXPECT_NE(m.find("unexpected 'layers.0.bias'"), std::string::npos) << m;
  }
}

// The Python side reads the file with json + numpy only (no safetensors package needed).
TEST(Checkpoint, ReadableFromPython) {
  testing::TempDir dir("dq-ckpt-py");
  std::string path = (dir / "m.safetensors").string();
  Rng r(4);
  nn::Linear lin(2, 3, r);
  nn::save_safetensors(lin, path);
  std::string py = dir / "read.py";
  fs::atomic_write(py, R"(
import json, struct, sys
import numpy as np
b = open(sys.argv[1], 'rb').read()
n = struct.unpack('<Q', b[:8])[0]
h = json.loads(b[8:8 + n])
e = h['weight']
s, t = e['data_offsets']
w = np.frombuffer(b[8 + n + s:8 + n + t], dtype='<f4').reshape(e['shape'])
print(e['dtype'], w.shape, '%.6f' % w.sum())
)");
  std::string cmd = std::string(DQ_PYTHON) + " " + py + " " + path + " > " + (dir / "out.txt").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  double s = 0;
  for (float v : lin.weight.value().vec()) s += v;
  char want[64];
  std::snprintf(want, sizeof want, "F32 (3, 2) %.6f\n", s);
  EXPECT_EQ(fs::read_file(dir / "out.txt"), want);
}

// float32 -> IEEE half, against numpy's float16 conversion (round to nearest even, overflow to
// infinity, subnormals): np.array(v, np.float32).astype(np.float16).view(np.uint16).
TEST(Safetensors, HalfPrecisionMatchesNumpy) {
  const std::vector<float> v = {0.0f, -0.0f, 1.0f, -2.5f, 0.1f, 3.14159f, 65504.0f, 65520.0f, 1e-5f, 6e-8f, 2e-8f,
                                -1e9f, 0.33333334f, 1.0009766f, 1.0004883f, 1.0014648f};
  const std::vector<uint16_t> want = {0x0,    0x8000, 0x3c00, 0xc100, 0x2e66, 0x4248, 0x7bff, 0x7c00,
                                      0xa8,   0x1,    0x0,    0xfc00, 0x3555, 0x3c01, 0x3c00, 0x3c02};
  const std::vector<double> back = {0.0, -0.0, 1.0, -2.5, 0.0999755859375, 3.140625, 65504.0, INFINITY,
                                    1.0013580322265625e-05, 5.960464477539063e-08, 0.0, -INFINITY, 0.333251953125,
                                    1.0009765625, 1.0, 1.001953125};
  for (size_t i = 0; i < v.size(); ++i) {
    EXPECT_EQ(safetensors::float_to_half(v[i]), want[i]) << v[i];
    EXPECT_EQ(static_cast<double>(safetensors::half_to_float(want[i])), back[i]) << std::hex << want[i];
  }
  // An F16 entry loads into a float model (widened).
  const auto e = safetensors::from_floats_f16(v.data(), {static_cast<int64_t>(v.size())});
  EXPECT_EQ(e.dtype, "F16");
  EXPECT_EQ(e.data.size(), 2 * v.size());
  const auto w = safetensors::to_floats(e, "test");
  for (size_t i = 0; i < v.size(); ++i) EXPECT_EQ(static_cast<double>(w[i]), back[i]);
  EXPECT_TRUE(std::isnan(safetensors::half_to_float(safetensors::float_to_half(NAN))));
}

}  // namespace
}  // namespace dq
