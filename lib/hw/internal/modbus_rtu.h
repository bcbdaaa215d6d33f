// hw internal: Modbus-RTU framing — the CRC-16 and the request/response frames of the three
// function codes the ROHand speaks (0x03 read holding registers, 0x06 write single register,
// 0x10 write multiple registers), as the Modbus over Serial Line spec v1.02 and OyMotion's
// "OHand ModBus-RTU Protocol V1.0" define them. The emulator (rohand_emulator.h) serves with it;
// the driver (rohand.h) talks through libmodbus, so the two ends are independent code.
#pragma once
#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

namespace dq::hw::rtu {

// CRC-16/MODBUS (polynomial 0xA001 reflected, initial 0xFFFF); sent low byte first.
uint16_t crc16(const uint8_t* data, size_t n);
// Appends the CRC of `frame` (low byte, then high byte).
void append_crc(std::vector<uint8_t>& frame);
bool crc_ok(const std::vector<uint8_t>& frame);

enum Function : uint8_t { kReadHolding = 0x03, kWriteSingle = 0x06, kWriteMultiple = 0x10 };
enum Exception : uint8_t {
  kIllegalFunction = 1,     // EC01
  kIllegalDataAddress = 2,  // EC02
  kIllegalDataValue = 3,    // EC03
  kDeviceFailure = 4,       // EC04 (the ROHand's sub-exception register says why)
};

// The complete length of a request whose first bytes are in `buf` (address, function, ...), or
// nullopt while too few bytes have arrived to know. Unknown functions: 4 (address, function, CRC).
std::optional<size_t> request_length(const std::vector<uint8_t>& buf);

std::vector<uint8_t> read_request(uint8_t node, uint16_t start, uint16_t count);
std::vector<uint8_t> write_multiple_request(uint8_t node, uint16_t start, const std::vector<uint16_t>& values);
std::vector<uint8_t> read_response(uint8_t node, const std::vector<uint16_t>& values);
std::vector<uint8_t> write_single_response(uint8_t node, uint16_t addr, uint16_t value);
std::vector<uint8_t> write_multiple_response(uint8_t node, uint16_t start, uint16_t count);
std::vector<uint8_t> exception_response(uint8_t node, uint8_t function, uint8_t code);

}  // namespace dq::hw::rtu
