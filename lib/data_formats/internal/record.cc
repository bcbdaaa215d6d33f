#include "data_formats/internal/record.h"

#include <bit>
#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "core/error.h"
#include "core/hash.h"

namespace dq::episode::internal {

RecordLayout RecordLayout::for_episode(int arm_dof, int cameras, int schema) {
  DQ_CHECK(schema == 1 || schema == 2);
  DQ_CHECK(cameras >= 0 && cameras <= kMaxCameras);
  RecordLayout L;
  L.arm_dof = arm_dof;
  L.cameras = schema >= 2 ? cameras : 0;
  size_t off = 0;
  auto add = [&](const char* name, const char* dtype, int count, bool scalar, size_t elem) {
    L.fields.push_back({name, dtype, count, scalar, off, elem * count});
    off += elem * count;
  };
  add("magic", "<u4", 1, true, 4);
  add("seq", "<u4", 1, true, 4);
  add("t", "<f8", 1, true, 8);
  add("tcp", "<f8", 7, false, 8);
  add("joints", "<f8", arm_dof, false, 8);
  add("hand", "<f8", kHandDof, false, 8);
  add("action_tcp", "<f8", 7, false, 8);
  add("action_hand", "<f8", kHandDof, false, 8);
  add("clutch", "|u1", 1, true, 1);
  add("pad", "|u1", 3, false, 1);
  add("buttons", "<u4", 1, true, 4);
  add("cam_mask", "<u4", 1, true, 4);
  if (L.cameras > 0) add("image_age_ms", "<f4", L.cameras, false, 4);
  add("crc32", "<u4", 1, true, 4);
  L.size = off;
  return L;
}

nlohmann::json RecordLayout::to_json() const {
  nlohmann::json f = nlohmann::json::array();
  for (const auto& x : fields) {
    nlohmann::json shape = x.scalar ? nlohmann::json::array() : nlohmann::json::array({x.count});
    f.push_back({x.name, x.dtype, shape, x.offset});
  }
  return {{"record_size", size}, {"byte_order", "little"}, {"fields", f},
          {"crc32", "zlib CRC-32 of bytes [0, record_size - 4)"}};
}

RecordLayout RecordLayout::from_json(const nlohmann::json& j, int arm_dof, int cameras, int schema, const std::string& where) {
  if (schema < 1 || schema > kSchemaVersion) throw Error(where, fmt::format("meta.json: schema version {} unknown", schema));
  if (cameras < 0 || cameras > kMaxCameras) throw Error(where, fmt::format("meta.json: {} cameras (at most {})", cameras, kMaxCameras));
  RecordLayout want = for_episode(arm_dof, cameras, schema);
  if (!j.is_object() || !j.contains("record_size") || !j.contains("fields"))
    throw Error(where, "meta.json: missing lowdim record layout");
  if (!j["record_size"].is_number_unsigned() || j["record_size"].get<size_t>() != want.size ||
      j["fields"] != want.to_json()["fields"])
    throw Error(where, fmt::format("meta.json: lowdim record layout differs from schema {} (record_size {} vs {})", schema,
                                   j["record_size"].dump(), want.size));
  return want;
}

bool RecordLayout::has(const std::string& name) const {
  for (const auto& f : fields)
    if (f.name == name) return true;
  return false;
}

const Field& RecordLayout::field(const std::string& name) const {
  for (const auto& f : fields)
    if (f.name == name) return f;
  DQ_CHECK(false);
  return fields[0];
}

namespace {
template <class T> void put(uint8_t* p, T v) { std::memcpy(p, &v, sizeof v); }
template <class T> T get(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
void put_doubles(uint8_t* p, const double* v, int n) { std::memcpy(p, v, 8 * n); }
void get_doubles(const uint8_t* p, double* v, int n) { std::memcpy(v, p, 8 * n); }
}  // namespace

// The record layout is little-endian; dq targets little-endian hosts (x86-64, aarch64).
static_assert(std::endian::native == std::endian::little, "dq episode I/O assumes a little-endian host");

void encode(const RecordLayout& L, const Frame& f, uint8_t* out) {
  DQ_CHECK(static_cast<int>(f.joints.size()) == L.arm_dof);
  std::memset(out, 0, L.size);
  size_t o = 0;
  put<uint32_t>(out + o, kRecordMagic); o += 4;
  put<uint32_t>(out + o, static_cast<uint32_t>(f.seq)); o += 4;
  put<double>(out + o, f.t); o += 8;
  put_doubles(out + o, f.tcp.data(), 7); o += 56;
  put_doubles(out + o, f.joints.data(), L.arm_dof); o += 8 * L.arm_dof;
  put_doubles(out + o, f.hand.data(), kHandDof); o += 8 * kHandDof;
  put_doubles(out + o, f.action_tcp.data(), 7); o += 56;
  put_doubles(out + o, f.action_hand.data(), kHandDof); o += 8 * kHandDof;
  out[o] = f.clutch; o += 4;
  put<uint32_t>(out + o, f.buttons); o += 4;
  put<uint32_t>(out + o, f.cam_mask); o += 4;
  if (L.cameras > 0) std::memcpy(out + o, f.image_age_ms.data(), 4 * static_cast<size_t>(L.cameras));
  put<uint32_t>(out + L.size - 4, crc32(out, L.size - 4));
}

RecordStatus check(const RecordLayout& L, const uint8_t* in) {
  if (get<uint32_t>(in) != kRecordMagic) return RecordStatus::kBadMagic;
  if (get<uint32_t>(in + L.size - 4) != crc32(in, L.size - 4)) return RecordStatus::kBadCrc;
  return RecordStatus::kOk;
}

void decode(const RecordLayout& L, const uint8_t* in, Frame* f) {
  size_t o = 4;
  f->seq = get<uint32_t>(in + o); o += 4;
  f->t = get<double>(in + o); o += 8;
  get_doubles(in + o, f->tcp.data(), 7); o += 56;
  f->joints.resize(L.arm_dof);
  get_doubles(in + o, f->joints.data(), L.arm_dof); o += 8 * L.arm_dof;
  get_doubles(in + o, f->hand.data(), kHandDof); o += 8 * kHandDof;
  get_doubles(in + o, f->action_tcp.data(), 7); o += 56;
  get_doubles(in + o, f->action_hand.data(), kHandDof); o += 8 * kHandDof;
  f->clutch = in[o]; o += 4;
  f->buttons = get<uint32_t>(in + o); o += 4;
  f->cam_mask = get<uint32_t>(in + o); o += 4;
  f->image_age_ms = Frame::nan_ages();
  if (L.cameras > 0) std::memcpy(f->image_age_ms.data(), in + o, 4 * static_cast<size_t>(L.cameras));
}

std::string first_non_finite(const Frame& f) {
  if (!std::isfinite(f.t)) return "t";
  for (double v : f.tcp) if (!std::isfinite(v)) return "tcp";
  for (double v : f.joints) if (!std::isfinite(v)) return "joints";
  for (double v : f.hand) if (!std::isfinite(v)) return "hand";
  for (double v : f.action_tcp) if (!std::isfinite(v)) return "action_tcp";
  for (double v : f.action_hand) if (!std::isfinite(v)) return "action_hand";
  for (float v : f.image_age_ms) if (std::isinf(v)) return "image_age_ms";  // NaN: not measured
  return "";
}

std::string image_rel_path(const std::string& cam, bool depth, int64_t seq) {
  return fmt::format("cameras/{}/{}/{:06d}.png", cam, depth ? "depth" : "color", seq);
}

}  // namespace dq::episode::internal
