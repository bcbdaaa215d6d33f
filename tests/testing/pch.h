// The test suite's one precompiled header: third-party and standard headers most tests include.
// Built once (by dq_testing) and reused by every test executable (tests/CMakeLists.txt), which
// roughly halves the suite's compile time together with -O1. Only headers that do not depend on
// any macro a test defines; dq's own headers stay out so editing them rebuilds only their users.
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
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
