// Fuzzes the Modbus-RTU framing (lib/hw/modbus_rtu.cc) the way the ROHand emulator's serve loop
// uses it on the bytes it receives: request_length() to cut frames from the stream, crc_ok() to
// accept them. Properties: a cut frame is at least address + function + CRC long and, for the
// functions the emulator answers, long enough for every field it reads; the frame builders'
// output, from values taken from the input, is cut back at its own length with a good CRC.
#include "hw/internal/modbus_rtu.h"

#include "tests/fuzz/fuzz_util.h"

namespace rtu = dq::hw::rtu;

namespace {

void check_built(const std::vector<uint8_t>& f, bool request) {
  DQ_FUZZ_CHECK(rtu::crc_ok(f));
  if (request) {
    const auto n = rtu::request_length(f);
    DQ_FUZZ_CHECK(n && *n == f.size());
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::vector<uint8_t> buf(data, data + size);
  // The stream, cut into frames as RoHandEmulator::serve() does.
  while (true) {
    const auto len = rtu::request_length(buf);
    if (!len || buf.size() < *len) break;
    DQ_FUZZ_CHECK(*len >= 4);
    std::vector<uint8_t> req(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(*len));
    buf.erase(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(*len));
    if (!rtu::crc_ok(req)) {
      buf.clear();
      break;
    }
    if (req[1] == rtu::kReadHolding || req[1] == rtu::kWriteSingle) DQ_FUZZ_CHECK(req.size() >= 6 + 2);
    if (req[1] == rtu::kWriteMultiple) DQ_FUZZ_CHECK(req.size() == 9 + static_cast<size_t>(req[6]));
  }
  // The builders, from the first bytes of the input.
  if (size >= 6) {
    const uint8_t node = data[0];
    const uint16_t a = static_cast<uint16_t>(data[1] << 8 | data[2]), n = static_cast<uint16_t>(data[3] << 8 | data[4]);
    check_built(rtu::read_request(node, a, n), true);
    std::vector<uint16_t> values;
    for (size_t i = 5; i + 1 < size && values.size() < 123; i += 2) values.push_back(static_cast<uint16_t>(data[i] << 8 | data[i + 1]));
    check_built(rtu::write_multiple_request(node, a, values), true);
    check_built(rtu::read_response(node, values), false);
    check_built(rtu::write_single_response(node, a, n), false);
    check_built(rtu::write_multiple_response(node, a, n), false);
    check_built(rtu::exception_response(node, data[5], data[5]), false);
  }
  return 0;
}
