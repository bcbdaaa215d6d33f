#include "trainers/hand_data.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"

namespace dq::trainers {
namespace stdfs = std::filesystem;

void check_finite_nonempty(const Eigen::MatrixXd& x, const std::string& name) {
  if (x.rows() == 0 || x.cols() == 0) throw Error(name, "no hand states (empty input)");
  for (int64_t i = 0; i < x.rows(); ++i)
    for (int64_t j = 0; j < x.cols(); ++j)
      if (!std::isfinite(x(i, j)))
        throw Error(name, fmt::format("hand state {} joint {} is {} (NaN/inf not allowed)", i, j, x(i, j)));
}

Eigen::MatrixXd parse_csv(const std::string& text, const std::string& name, std::vector<std::string>* header) {
  std::vector<std::vector<double>> rows;
  std::istringstream in(text);
  std::string line;
  int64_t lineno = 0;
  size_t cols = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos || line[line.find_first_not_of(" \t")] == '#') continue;
    std::replace(line.begin(), line.end(), ',', ' ');
    std::replace(line.begin(), line.end(), ';', ' ');
    std::istringstream ls(line);
    std::vector<std::string> tok;
    for (std::string t; ls >> t;) tok.push_back(t);
    std::vector<double> v;
    bool numeric = true;
    for (auto& t : tok) {
      char* end = nullptr;
      double d = std::strtod(t.c_str(), &end);
      if (end == t.c_str() || *end != '\0') {
        numeric = false;
        break;
      }
      v.push_back(d);
    }
    if (!numeric) {
      if (rows.empty() && cols == 0) {  // header row
        if (header) *header = tok;
        cols = tok.size();
        continue;
      }
      throw Error(fmt::format("{}:{}", name, lineno), "not a row of numbers: '" + line + "'");
    }
    if (cols == 0) cols = v.size();
    if (v.size() != cols)
      throw Error(fmt::format("{}:{}", name, lineno), fmt::format("{} values, expected {}", v.size(), cols));
    rows.push_back(std::move(v));
  }
  Eigen::MatrixXd x(static_cast<int64_t>(rows.size()), static_cast<int64_t>(cols));
  for (size_t i = 0; i < rows.size(); ++i)
    for (size_t j = 0; j < cols; ++j) x(i, j) = rows[i][j];
  return x;
}

namespace {
Eigen::MatrixXd episode_field(const episode::Episode& ep, const std::string& field) {
  if (field == "state") return ep.hand_states();
  if (field == "action") return ep.hand_actions();
  throw UsageError("hand field must be 'state' or 'action', got '" + field + "'");
}
}  // namespace

HandStates load_hand_states(const std::string& path, const HandSelect& sel) {
  HandStates h;
  h.path = path;
  if (!stdfs::exists(path)) throw Error(path, "no such file or directory");
  if (stdfs::is_directory(path)) {
    if (stdfs::exists(stdfs::path(path) / "meta.json")) {  // a single episode
      if (!sel.split.empty()) throw UsageError("a split needs a dataset, not a single episode");
      auto ep = episode::Episode::open(path);
      if (!sel.task.empty() && ep.meta().task != sel.task)
        throw Error(path, fmt::format("episode is task '{}', not '{}'", ep.meta().task, sel.task));
      h.kind = "episode";
      h.x = episode_field(ep, sel.field);
      h.hash = ep.content_hash();
      h.episode_dirs.push_back(path);
      h.episode_start = {0, h.x.rows()};
    } else {
      auto ds = episode::Dataset::open(path);
      h.kind = "dataset";
      h.hash = ds.fingerprint();
      std::set<std::string> wanted;
      if (!sel.split.empty())
        for (auto& n : ds.split(sel.split, sel.part)) wanted.insert(n);
      std::vector<Eigen::MatrixXd> parts;
      int64_t total = 0;
      for (size_t i = 0; i < ds.episodes().size(); ++i) {
        const auto& s = ds.episodes()[i];
        if (!sel.split.empty() && !wanted.count(s.name)) continue;
        if (!sel.task.empty() && s.task != sel.task) continue;
        auto ep = ds.episode(i);
        Eigen::MatrixXd m = episode_field(ep, sel.field);
        h.episode_dirs.push_back(ds.episode_dir(i).string());
        h.episode_start.push_back(total);
        total += m.rows();
        parts.push_back(std::move(m));
      }
      h.episode_start.push_back(total);
      if (h.episode_dirs.empty())
        throw Error(path, "no episodes selected" + (sel.task.empty() ? std::string() : " for task '" + sel.task + "'") +
                              (sel.split.empty() ? std::string() : " in split " + sel.split + "/" + sel.part));
      h.x.resize(total, episode::kHandDof);
      int64_t r = 0;
      for (auto& m : parts) {
        if (m.rows()) h.x.middleRows(r, m.rows()) = m;
        r += m.rows();
      }
    }
    for (auto* n : episode::kHandJointNames) h.joint_names.push_back(n);
  } else {
    if (!sel.task.empty() || !sel.split.empty())
      throw UsageError("a task or split selects episodes of a dataset; " + path + " is a file");
    std::string ext = stdfs::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    h.hash = sha256_file(path);
    if (ext == ".npy") {
      h.kind = "npy";
      auto a = npy::load(path);
      if (a.shape.size() != 2)
        throw Error(path, fmt::format("expected an N x D array of hand states, got {} dimension(s)", a.shape.size()));
      auto v = npy::to_doubles(a, path);
      h.x.resize(a.shape[0], a.shape[1]);
      for (int64_t i = 0; i < a.shape[0]; ++i)
        for (int64_t j = 0; j < a.shape[1]; ++j) h.x(i, j) = v[i * a.shape[1] + j];
    } else if (ext == ".csv" || ext == ".txt") {
      h.kind = "csv";
      h.x = parse_csv(fs::read_file(path), path, &h.joint_names);
    } else {
      throw Error(path, "unknown input kind: give a dataset directory, an episode, a .npy or a .csv");
    }
    if (h.joint_names.size() != static_cast<size_t>(h.x.cols())) {
      h.joint_names.clear();
      for (int64_t j = 0; j < h.x.cols(); ++j) h.joint_names.push_back("joint_" + std::to_string(j));
    }
  }
  check_finite_nonempty(h.x, path);
  return h;
}

}  // namespace dq::trainers
