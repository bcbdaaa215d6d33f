#include "policy/codec.h"

#include <vector>

#include <fmt/format.h>

#include "core/error.h"
#include "core/geometry.h"
#include "data_formats/episode.h"
#include "quant/reindex.h"

namespace dq::policy {

using nlohmann::json;
static_assert(kHandDim == episode::kHandDof, "the policy's hand is the episode's hand");

bool uses_codes(HandScheme s) { return s == HandScheme::kClassify || s == HandScheme::kCode; }

int hand_target_dim(HandScheme s, int hand_dim) {
  switch (s) {
    case HandScheme::kRaw:
    case HandScheme::kSeparate: return hand_dim;
    case HandScheme::kCode: return 1;
    case HandScheme::kClassify: return 0;
  }
  return 0;
}

int action_dim(HandScheme s, int hand_dim) { return kArmDim + hand_target_dim(s, hand_dim); }

int decoded_dim(HandScheme s, int num_codes, int hand_dim) {
  return s == HandScheme::kClassify ? kArmDim + num_codes : action_dim(s, hand_dim);
}

json Normalization::to_json() const {
  auto v = [](const auto& m) { return std::vector<double>(m.data(), m.data() + m.size()); };
  return {{"xyz_min", v(xyz_min)}, {"xyz_max", v(xyz_max)}, {"hand_min", v(hand_min)}, {"hand_max", v(hand_max)},
          {"num_codes", num_codes}};
}

Normalization Normalization::from_json(const json& j, const std::string& where) {
  Normalization n;
  try {
    auto a = j.at("xyz_min").get<std::vector<double>>(), b = j.at("xyz_max").get<std::vector<double>>();
    auto c = j.at("hand_min").get<std::vector<double>>(), d = j.at("hand_max").get<std::vector<double>>();
    if (a.size() != 3 || b.size() != 3 || c.empty() || c.size() != d.size())
      throw Error(where, fmt::format("normalisation has wrong sizes (xyz_min {}, xyz_max {}: 3; hand_min {}, hand_max {}: "
                                     "equal, >= 1)", a.size(), b.size(), c.size(), d.size()));
    n.xyz_min = Eigen::Vector3d(a.data());
    n.xyz_max = Eigen::Vector3d(b.data());
    n.hand_min = Eigen::Map<const Eigen::VectorXd>(c.data(), static_cast<Eigen::Index>(c.size()));
    n.hand_max = Eigen::Map<const Eigen::VectorXd>(d.data(), static_cast<Eigen::Index>(d.size()));
    n.num_codes = j.at("num_codes").get<int>();
  } catch (const json::exception& e) {
    throw Error(where, std::string("bad normalisation: ") + e.what());
  }
  return n;
}

void point_features(const float* xyz, const float* rgb, int64_t n, float* out) {
  for (int64_t j = 0; j < n; ++j) {
    float* f = out + kFeatureDim * j;
    for (int k = 0; k < 3; ++k) {
      f[k] = xyz[3 * j + k];
      f[3 + k] = (rgb[3 * j + k] - kImageNetMean[k]) / kImageNetStd[k];
    }
  }
}

bool encode_action(const Eigen::Vector3d& pos, const Eigen::Matrix3d& rot, const double* hand, int code,
                   const Normalization& n, HandScheme scheme, float* out) {
  bool in_range = true;
  for (int k = 0; k < 3; ++k) {
    double x = (pos[k] - n.xyz_min[k]) / (n.xyz_max[k] - n.xyz_min[k]) * 2 - 1;
    in_range &= x >= -1.0001 && x <= 1.0001;
    out[k] = static_cast<float>(x);
  }
  auto r6 = geom::matrix_to_6d(rot);
  for (int k = 0; k < 6; ++k) out[3 + k] = static_cast<float>(r6[k]);
  switch (scheme) {
    case HandScheme::kRaw:
    case HandScheme::kSeparate:
      for (int j = 0; j < n.hand_dim(); ++j) {
        double range = n.hand_max[j] - n.hand_min[j];
        double x = range > 1e-9 ? (hand[j] - n.hand_min[j]) / range * 2 - 1 : 0.0;
        in_range &= x >= -1.0001 && x <= 1.0001;
        out[kArmDim + j] = static_cast<float>(x);
      }
      break;
    case HandScheme::kCode: out[kArmDim] = static_cast<float>(quant::index_to_scaled(code, n.num_codes)); break;
    case HandScheme::kClassify: break;
  }
  return in_range;
}

void decode_prediction(const Prediction& p, const Normalization& n, HandScheme scheme, int num_codes, int horizon,
                       double* out) {
  const int D = decoded_dim(scheme, num_codes, n.hand_dim());
  const int J = n.hand_dim();
  for (int h = 0; h < horizon; ++h) {
    double* o = out + static_cast<int64_t>(h) * D;
    for (int k = 0; k < kArmDim; ++k) o[k] = p.arm[static_cast<int64_t>(h) * kArmDim + k];
    for (int k = 0; k < 3; ++k) o[k] = (o[k] + 1) / 2 * (n.xyz_max[k] - n.xyz_min[k]) + n.xyz_min[k];
    switch (scheme) {
      case HandScheme::kRaw:
      case HandScheme::kSeparate:
        for (int j = 0; j < J; ++j) {
          double x = p.hand[static_cast<int64_t>(h) * J + j];
          o[kArmDim + j] = (x + 1) / 2 * (n.hand_max[j] - n.hand_min[j]) + n.hand_min[j];
        }
        break;
      case HandScheme::kCode: o[kArmDim] = p.hand[h]; break;
      case HandScheme::kClassify:
        for (int k = 0; k < num_codes; ++k) o[kArmDim + k] = p.hand[static_cast<int64_t>(h) * num_codes + k];
        break;
    }
  }
}

ActionTarget parse_action_target(const std::string& s, const std::string& where) {
  if (s == "command") return ActionTarget::kCommand;
  if (s == "state") return ActionTarget::kState;
  throw Error(where, "unknown action_source '" + s + "' (command | state)");
}

const char* action_target_name(ActionTarget t) { return t == ActionTarget::kCommand ? "command" : "state"; }

namespace {
std::string string_of(const json& j, const char* what, const std::string& where) {
  if (!j.is_string()) throw Error(where, fmt::format("'{}' must be a string", what));
  return j.get<std::string>();
}
}  // namespace

json table_to_json(const HandScheme& h) { return hand_scheme_name(h); }
void table_from_json(const json& j, HandScheme& h, const std::string& where) {
  try {
    h = parse_hand_scheme(string_of(j, "hand", where));
  } catch (const UsageError& e) {
    throw Error(where, e.what());
  }
}
json table_to_json(const ActionTarget& t) { return action_target_name(t); }
void table_from_json(const json& j, ActionTarget& t, const std::string& where) {
  t = parse_action_target(string_of(j, "action_source", where), where);
}
json table_to_json(const Normalization& n) { return n.to_json(); }
void table_from_json(const json& j, Normalization& n, const std::string& where) { n = Normalization::from_json(j, where); }

}  // namespace dq::policy
