#include "hw/internal/modbus_rtu.h"

namespace dq::hw::rtu {

uint16_t crc16(const uint8_t* data, size_t n) {
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < n; ++i) {
    crc ^= data[i];
    for (int b = 0; b < 8; ++b) crc = (crc & 1) ? static_cast<uint16_t>((crc >> 1) ^ 0xA001) : static_cast<uint16_t>(crc >> 1);
  }
  return crc;
}

void append_crc(std::vector<uint8_t>& f) {
  uint16_t c = crc16(f.data(), f.size());
  f.push_back(static_cast<uint8_t>(c & 0xFF));
  f.push_back(static_cast<uint8_t>(c >> 8));
}

bool crc_ok(const std::vector<uint8_t>& f) {
  if (f.size() < 4) return false;
  uint16_t c = crc16(f.data(), f.size() - 2);
  return f[f.size() - 2] == (c & 0xFF) && f[f.size() - 1] == (c >> 8);
}

std::optional<size_t> request_length(const std::vector<uint8_t>& b) {
  if (b.size() < 2) return std::nullopt;
  switch (b[1]) {
    case kReadHolding:
    case kWriteSingle: return 8;
    case kWriteMultiple:
      if (b.size() < 7) return std::nullopt;
      return 9 + static_cast<size_t>(b[6]);
    default: return 4;
  }
}

namespace {
void put16(std::vector<uint8_t>& f, uint16_t v) {
  f.push_back(static_cast<uint8_t>(v >> 8));
  f.push_back(static_cast<uint8_t>(v & 0xFF));
}
}  // namespace

std::vector<uint8_t> read_request(uint8_t node, uint16_t start, uint16_t count) {
  std::vector<uint8_t> f = {node, kReadHolding};
  put16(f, start);
  put16(f, count);
  append_crc(f);
  return f;
}

std::vector<uint8_t> write_multiple_request(uint8_t node, uint16_t start, const std::vector<uint16_t>& values) {
  std::vector<uint8_t> f = {node, kWriteMultiple};
  put16(f, start);
  put16(f, static_cast<uint16_t>(values.size()));
  f.push_back(static_cast<uint8_t>(2 * values.size()));
  for (uint16_t v : values) put16(f, v);
  append_crc(f);
  return f;
}

std::vector<uint8_t> read_response(uint8_t node, const std::vector<uint16_t>& values) {
  std::vector<uint8_t> f = {node, kReadHolding, static_cast<uint8_t>(2 * values.size())};
  for (uint16_t v : values) put16(f, v);
  append_crc(f);
  return f;
}

std::vector<uint8_t> write_single_response(uint8_t node, uint16_t addr, uint16_t value) {
  std::vector<uint8_t> f = {node, kWriteSingle};
  put16(f, addr);
  put16(f, value);
  append_crc(f);
  return f;
}

std::vector<uint8_t> write_multiple_response(uint8_t node, uint16_t start, uint16_t count) {
  std::vector<uint8_t> f = {node, kWriteMultiple};
  put16(f, start);
  put16(f, count);
  append_crc(f);
  return f;
}

std::vector<uint8_t> exception_response(uint8_t node, uint8_t function, uint8_t code) {
  std::vector<uint8_t> f = {node, static_cast<uint8_t>(function | 0x80), code};
  append_crc(f);
  return f;
}

}  // namespace dq::hw::rtu
