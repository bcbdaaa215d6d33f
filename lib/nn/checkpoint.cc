#include "nn/checkpoint.h"

#include <cstring>
#include <set>

#include <fmt/format.h>

#include "core/error.h"
#include "data_formats/safetensors.h"

namespace dq::nn {

void save_safetensors(const Module& m, const std::string& path, const std::map<std::string, std::string>& metadata) {
  safetensors::File f;
  f.metadata = metadata;
  for (auto& [name, v] : m.named_parameters())
    f.tensors[name] = safetensors::from_floats(v.value().data(), v.shape().vec());
  for (auto& [name, t] : m.named_buffers()) f.tensors[name] = safetensors::from_floats(t->data(), t->shape().vec());
  safetensors::save(path, f);
}

std::map<std::string, std::string> load_safetensors(Module& m, const std::string& path) {
  safetensors::File f = safetensors::load(path);
  std::vector<std::pair<std::string, Tensor*>> targets;
  std::vector<Var> keep;  // parameter handles, so the Tensor* below stay valid
  for (auto& [name, v] : m.named_parameters()) {
    keep.push_back(v);
    targets.emplace_back(name, &keep.back().mutable_value());
  }
  // keep may have reallocated: rebuild pointers now that it is complete.
  for (size_t i = 0; i < keep.size(); ++i) targets[i].second = &keep[i].mutable_value();
  for (auto& b : m.named_buffers()) targets.push_back(b);
  std::vector<std::string> problems;
  std::set<std::string> expected;
  for (auto& [name, t] : targets) {
    expected.insert(name);
    auto it = f.tensors.find(name);
    if (it == f.tensors.end()) {
      problems.push_back(fmt::format("missing '{}' (expected F32 {})", name, t->shape().str()));
      continue;
    }
    const auto& e = it->second;
    Shape s(e.shape);
    if (e.dtype != "F32" && e.dtype != "F16" && e.dtype != "BF16")
      problems.push_back(fmt::format("'{}' has dtype {}, expected F32 (or F16 / BF16)", name, e.dtype));
    else if (s != t->shape())
      problems.push_back(fmt::format("'{}' has shape {}, expected {}", name, s.str(), t->shape().str()));
  }
  for (auto& [name, e] : f.tensors)
    if (!expected.count(name)) problems.push_back(fmt::format("unexpected '{}' ({} {})", name, e.dtype, Shape(e.shape).str()));
  if (!problems.empty()) {
    std::string msg = fmt::format("checkpoint does not match the model ({} problem{}): ", problems.size(),
                                  problems.size() > 1 ? "s" : "");
    for (size_t i = 0; i < problems.size(); ++i) msg += (i ? "; " : "") + problems[i];
    throw Error(path, msg);
  }
  for (auto& [name, t] : targets) {
    const auto& e = f.tensors[name];
    if (e.dtype == "F32") {
      std::memcpy(t->data(), e.data.data(), sizeof(float) * t->numel());
    } else {  // half-precision weights (dq export --half, or PyTorch's) widen to float32
      const std::vector<float> v = safetensors::to_floats(e, path + ": " + name);
      std::copy(v.begin(), v.end(), t->data());
    }
  }
  return f.metadata;
}

}  // namespace dq::nn
