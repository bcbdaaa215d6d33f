// The precompiled header of dq's own libraries (cmake/DqPch.cmake): the standard and third-party
// headers most translation units include, parsed once per build instead of once per file. Only
// headers that depend on no macro a target defines; dq's own headers stay out, so editing one
// rebuilds only the files that include it.
#pragma once
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
