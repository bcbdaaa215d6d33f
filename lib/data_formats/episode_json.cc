// JSON encodings of episode metadata and annotations, and schema-version policy.
#include <limits>
#include <type_traits>

#include <fmt/format.h>

#include "core/error.h"
#include "data_formats/episode.h"

namespace dq::episode {

using nlohmann::json;

namespace {

// A field's value as T, or dq::Error naming the field: every wrong type (a number where a string
// goes, a string where a bool goes, ...) is refused, never a JSON exception escaping the reader;
// an integer field must hold an integer that fits T (nlohmann would truncate 2.5 to 2, and a
// float beyond T's range has no defined conversion).
template <class T>
T as(const json& v, const char* key, const std::string& where) {
  if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
    using L = std::numeric_limits<T>;
    bool fits = false;
    if (v.is_number_unsigned()) {
      fits = v.get<uint64_t>() <= static_cast<uint64_t>(L::max());
    } else if (v.is_number_integer()) {
      const int64_t x = v.get<int64_t>();
      fits = x >= static_cast<int64_t>(L::min()) && (x < 0 || static_cast<uint64_t>(x) <= static_cast<uint64_t>(L::max()));
    }
    if (!fits) throw Error(where, fmt::format("field '{}' must be a whole number in range, not {}", key, v.dump()));
  }
  try {
    return v.get<T>();
  } catch (const json::exception&) {
    throw Error(where, fmt::format("field '{}' has the wrong type: {}", key, v.dump()));
  }
}

template <class T>
T need(const json& j, const char* key, const std::string& where) {
  if (!j.contains(key)) throw Error(where, fmt::format("missing field '{}'", key));
  return as<T>(j.at(key), key, where);
}

template <class T>
T opt(const json& j, const char* key, T def, const std::string& where) {
  if (!j.contains(key) || j.at(key).is_null()) return def;
  return as<T>(j.at(key), key, where);
}

template <size_t N>
std::array<double, N> need_array(const json& j, const char* key, const std::string& where) {
  auto v = need<std::vector<double>>(j, key, where);
  if (v.size() != N) throw Error(where, fmt::format("field '{}' must have {} numbers, has {}", key, N, v.size()));
  std::array<double, N> a;
  std::copy(v.begin(), v.end(), a.begin());
  for (double x : a)
    if (!std::isfinite(x)) throw Error(where, fmt::format("field '{}' has a non-finite value", key));
  return a;
}

}  // namespace

json to_json(const CameraInfo& c) {
  return {{"name", c.name},
          {"serial", c.serial},
          {"model", c.model},
          {"width", c.width},
          {"height", c.height},
          {"K", c.K},
          {"distortion", c.distortion},
          {"depth_scale", c.depth_scale},
          {"base_T_cam", c.base_T_cam},
          {"has_color", c.has_color},
          {"has_depth", c.has_depth}};
}

CameraInfo camera_from_json(const json& c, const std::string& w) {
  if (!c.is_object()) throw Error(w, "camera is not a JSON object");
  CameraInfo ci;
  ci.name = need<std::string>(c, "name", w);
  if (ci.name.empty() || ci.name.find('/') != std::string::npos || ci.name[0] == '.')
    throw Error(w, "invalid camera name '" + ci.name + "'");
  ci.serial = opt<std::string>(c, "serial", "", w);
  ci.model = opt<std::string>(c, "model", "", w);
  ci.width = need<int>(c, "width", w);
  ci.height = need<int>(c, "height", w);
  if (ci.width <= 0 || ci.height <= 0) throw Error(w, "image size must be positive");
  ci.K = need_array<9>(c, "K", w);
  ci.distortion = opt<std::vector<double>>(c, "distortion", {}, w);
  ci.depth_scale = need<double>(c, "depth_scale", w);
  ci.base_T_cam = need_array<16>(c, "base_T_cam", w);
  ci.has_color = opt<bool>(c, "has_color", true, w);
  ci.has_depth = opt<bool>(c, "has_depth", true, w);
  return ci;
}

json to_json(const Meta& m) {
  json cams = json::array();
  for (const auto& c : m.cameras) cams.push_back(to_json(c));
  return {{"schema", "dq.episode"},
          {"schema_version", m.schema_version},
          {"task", m.task},
          {"operator", m.operator_name},
          {"source", m.source},
          {"robot", m.robot},
          {"hand", m.hand},
          {"hand_joints", kHandJointNames},
          {"arm_dof", m.arm_dof},
          {"control_rate_hz", m.control_rate_hz},
          {"start_time_unix", m.start_time_unix},
          {"cameras", cams},
          {"notes", m.notes},
          {"extra", m.extra},
          {"dq_version", m.dq_version},
          {"created_utc", m.created_utc}};
}

Meta meta_from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw Error(where, "not a JSON object");
  if (opt<std::string>(j, "schema", "", where) != "dq.episode") throw Error(where, "not a dq episode (schema != \"dq.episode\")");
  Meta m;
  m.schema_version = need<int>(j, "schema_version", where);
  if (m.schema_version > kSchemaVersion)
    throw Error(where, fmt::format("episode schema version {} is newer than this dq supports ({}); upgrade dq",
                                   m.schema_version, kSchemaVersion));
  if (m.schema_version < 1) throw Error(where, fmt::format("invalid schema version {}", m.schema_version));
  // Version 1 is the first schema; migrations from older versions go here as they appear.
  m.task = need<std::string>(j, "task", where);
  m.operator_name = opt<std::string>(j, "operator", "", where);
  m.source = opt<std::string>(j, "source", "real", where);
  m.robot = opt<std::string>(j, "robot", "", where);
  m.hand = opt<std::string>(j, "hand", "", where);
  m.arm_dof = need<int>(j, "arm_dof", where);
  if (m.arm_dof < 0 || m.arm_dof > 16) throw Error(where, fmt::format("arm_dof {} out of range 0..16", m.arm_dof));
  m.control_rate_hz = need<double>(j, "control_rate_hz", where);
  if (!(m.control_rate_hz > 0)) throw Error(where, "control_rate_hz must be positive");
  m.start_time_unix = opt<double>(j, "start_time_unix", 0.0, where);
  m.notes = opt<std::string>(j, "notes", "", where);
  m.extra = j.contains("extra") ? j["extra"] : json::object();
  m.dq_version = opt<std::string>(j, "dq_version", "", where);
  m.created_utc = opt<std::string>(j, "created_utc", "", where);
  if (!j.contains("cameras") || !j["cameras"].is_array()) throw Error(where, "missing 'cameras' array");
  for (size_t i = 0; i < j["cameras"].size(); ++i)
    m.cameras.push_back(camera_from_json(j["cameras"][i], where + fmt::format(": cameras[{}]", i)));
  return m;
}

json to_json(const Annotations& a) {
  json ph = json::array();
  for (const auto& p : a.phases) ph.push_back({{"name", p.name}, {"success", p.success}, {"frame", p.frame}});
  return {{"schema", "dq.annotations"}, {"outcome", a.outcome}, {"phases", ph}, {"notes", a.notes}, {"extra", a.extra}};
}

Annotations annotations_from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw Error(where, "not a JSON object");
  Annotations a;
  a.outcome = opt<std::string>(j, "outcome", "unknown", where);
  static const char* kOutcomes[] = {"success", "failure", "aborted", "unknown"};
  if (std::find(std::begin(kOutcomes), std::end(kOutcomes), a.outcome) == std::end(kOutcomes))
    throw Error(where, "invalid outcome '" + a.outcome + "' (success|failure|aborted|unknown)");
  if (j.contains("phases")) {
    for (const auto& p : j["phases"])
      a.phases.push_back({need<std::string>(p, "name", where), opt<bool>(p, "success", false, where), opt<int64_t>(p, "frame", -1, where)});
  }
  a.notes = opt<std::string>(j, "notes", "", where);
  a.extra = j.contains("extra") ? j["extra"] : json::object();
  return a;
}

// ---- ROHand units ------------------------------------------------------------------------

double rohand_angle_to_rad(int16_t cd) { return cd / 100.0 * M_PI / 180.0; }

int16_t rad_to_rohand_angle(double rad) {
  double cd = std::round(rad * 180.0 / M_PI * 100.0);
  return static_cast<int16_t>(std::clamp(cd, -32768.0, 32767.0));
}

const std::array<HandJointRange, kHandDof>& rohand_default_ranges() {
  // Nominal angle ranges of the ROHand's joints, open -> fully bent (EPISODE.md "Hand units").
  // Calibrate per hand; episodes store measured angles, so these only convert position targets.
  static const std::array<HandJointRange, kHandDof> r = {{
      {0.0, 0.63},   // thumb flexion (~36 deg)
      {0.0, 1.57},   // index
      {0.0, 1.57},   // middle
      {0.0, 1.57},   // ring
      {0.0, 1.57},   // little
      {0.0, M_PI / 2},  // thumb rotation: 0 = side-palm (pos 0), 90 deg = palm (pos 65535)
  }};
  return r;
}

uint16_t rad_to_rohand_position(double rad, const HandJointRange& r) {
  double f = (rad - r.open_rad) / (r.bent_rad - r.open_rad);
  return static_cast<uint16_t>(std::lround(std::clamp(f, 0.0, 1.0) * 65535.0));
}

double rohand_position_to_rad(uint16_t pos, const HandJointRange& r) {
  return r.open_rad + (pos / 65535.0) * (r.bent_rad - r.open_rad);
}

}  // namespace dq::episode
