// trainers: hand states for the quantizer, from a dq dataset (every frame of every
// selected episode) or from a plain N x D .npy / .csv file, checked before use.
#pragma once
#include <string>
#include <vector>

#include <Eigen/Core>

namespace dq::trainers {

struct HandSelect {
  std::string task;           // only episodes of this task (dataset input)
  std::string split, part = "train";  // only episodes of this split part (see dq data split)
  std::string field = "state";        // "state" (measured hand joints) or "action" (commanded)
};

struct HandStates {
  Eigen::MatrixXd x;  // N x D
  std::string kind;   // "dataset", "episode", "npy", "csv"
  std::string path;
  std::string hash;   // dataset fingerprint / episode content hash / file SHA-256
  std::vector<std::string> joint_names;
  // Dataset input: episode directories and the first row of each in x (plus a final N).
  std::vector<std::string> episode_dirs;
  std::vector<int64_t> episode_start;
};

// Loads and checks: non-empty, finite (names the first bad row and column). Throws dq::Error.
HandStates load_hand_states(const std::string& path, const HandSelect& sel = {});

// Parses CSV text of numbers (comma or whitespace separated, optional header row of names).
Eigen::MatrixXd parse_csv(const std::string& text, const std::string& name, std::vector<std::string>* header = nullptr);

// Throws dq::Error(name, ...) if x is empty or has a NaN/inf.
void check_finite_nonempty(const Eigen::MatrixXd& x, const std::string& name);

}  // namespace dq::trainers
