// Internal: the fixed-size little-endian low-dim record of lowdim.bin (EPISODE.md §Low-dim log).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data_formats/episode.h"

namespace dq::episode::internal {

inline constexpr uint32_t kRecordMagic = 0x31525144;  // bytes "DQR1"

struct Field {
  std::string name, dtype;  // numpy descr, e.g. "<f8"
  int count;                // elements (shape [count], or scalar when count == 1 and scalar)
  bool scalar;
  size_t offset, size;      // bytes
};

struct RecordLayout {
  int arm_dof = 0;
  int cameras = 0;  // image_age_ms values per record (0: no such field, schema 1)
  size_t size = 0;
  std::vector<Field> fields;

  // The record of schema `schema` (1 or 2; 2 adds image_age_ms, one <f4 per camera, before the CRC).
  static RecordLayout for_episode(int arm_dof, int cameras, int schema = kSchemaVersion);
  static RecordLayout for_arm_dof(int arm_dof) { return for_episode(arm_dof, 0, 1); }  // schema 1
  // The layout as stored in meta.json "lowdim": {"record_size":..,"fields":[[name,dtype,shape,offset],...]}.
  nlohmann::json to_json() const;
  // Checks that a stored layout equals the one its schema version has for arm_dof and the cameras.
  static RecordLayout from_json(const nlohmann::json& j, int arm_dof, int cameras, int schema, const std::string& where);
  bool has(const std::string& name) const;
  const Field& field(const std::string& name) const;
};

void encode(const RecordLayout& L, const Frame& f, uint8_t* out);  // fills CRC

enum class RecordStatus { kOk, kBadMagic, kBadCrc };
RecordStatus check(const RecordLayout& L, const uint8_t* in);
void decode(const RecordLayout& L, const uint8_t* in, Frame* f);

// "" if all values are finite, else the name of the first non-finite field.
std::string first_non_finite(const Frame& f);

// Image file names: cameras/<cam>/{color,depth}/<seq, 6 digits>.png
std::string image_rel_path(const std::string& cam, bool depth, int64_t seq);

}  // namespace dq::episode::internal
