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
  size_t size = 0;
  std::vector<Field> fields;

  static RecordLayout for_arm_dof(int arm_dof);
  // The layout as stored in meta.json "lowdim": {"record_size":..,"fields":[[name,dtype,shape,offset],...]}.
  nlohmann::json to_json() const;
  // Checks that a stored layout equals the one this dq writes for its arm_dof.
  static RecordLayout from_json(const nlohmann::json& j, int arm_dof, const std::string& where);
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
