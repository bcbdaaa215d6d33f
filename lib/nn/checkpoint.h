// dq/nn: module parameters to and from safetensors files (float32; F16 / BF16 files load too,
// widened), so PyTorch can load them with safetensors.torch.load_file and vice versa.
#pragma once
#include <map>
#include <string>

#include "nn/module.h"

namespace dq::nn {

// Every parameter and buffer of `m` under its dotted name; `metadata` goes to __metadata__.
void save_safetensors(const Module& m, const std::string& path, const std::map<std::string, std::string>& metadata = {});

// Loads values into `m`'s parameters and buffers. Names, shapes and dtypes must match
// exactly; otherwise throws dq::Error(path, ...) listing every missing, unexpected,
// mis-shaped or mis-typed tensor. Returns the file's metadata.
std::map<std::string, std::string> load_safetensors(Module& m, const std::string& path);

}  // namespace dq::nn
