#include "hw/rohand.h"

#include <cerrno>
#include <cmath>

#include <fmt/format.h>
#include <modbus.h>

#include "core/error.h"

namespace dq::hw {

const char* rohand_status_name(int s) {
  switch (s) {
    case 0: return "opening";
    case 1: return "closing";
    case 2: return "position reached";
    case 3: return "over current";
    case 4: return "force reached";
    case 5: return "stuck";
  }
  return "unknown status";
}

const char* rohand_sub_exception_name(int c) {
  switch (c) {
    case 1: return "ERR_STATUS_INIT (initialising)";
    case 2: return "ERR_STATUS_CALI (waiting for calibration)";
    case 3: return "ERR_INVALID_DATA (invalid register value)";
    case 4: return "ERR_STATUS_STUCK (motor stuck)";
    case 5: return "ERR_OP_FAILED (operation failed)";
    case 6: return "ERR_SAVE_FAILED (save failed)";
  }
  return "unknown sub-exception";
}

RoHand::RoHand(const std::string& port, const RoHandOptions& opt) : port_(port), opt_(opt) {
  if (opt.node_id < 1 || opt.node_id > 247) throw Error(port, fmt::format("node id {} outside 1..247", opt.node_id));
  ctx_ = modbus_new_rtu(port.c_str(), opt.baud, 'N', 8, 1);
  if (!ctx_) throw Error(port, fmt::format("cannot create a Modbus-RTU context: {}", modbus_strerror(errno)));
  modbus_set_slave(ctx_, opt.node_id);
  const double t = opt.timeout_s;
  modbus_set_response_timeout(ctx_, static_cast<uint32_t>(t), static_cast<uint32_t>((t - std::floor(t)) * 1e6));
  if (modbus_connect(ctx_) != 0) {
    const int e = errno;
    modbus_free(ctx_);
    ctx_ = nullptr;
    throw Error(port, fmt::format("cannot open the serial port: {}", modbus_strerror(e)));
  }
  uint16_t v = 0;
  try {
    read_registers(rohand_reg::kProtocolVersion, 1, &v);
  } catch (...) {
    modbus_close(ctx_);
    modbus_free(ctx_);
    ctx_ = nullptr;
    throw;
  }
  protocol_version_ = v;
}

RoHand::~RoHand() {
  if (ctx_) {
    modbus_close(ctx_);
    modbus_free(ctx_);
  }
}

void RoHand::fail(const char* what, int addr, int err) {
  std::string why;
  if (err == ETIMEDOUT)
    why = fmt::format("no answer from ROHand node {} within {:.0f} ms ({} tries)", opt_.node_id, 1000 * opt_.timeout_s,
                      opt_.retries + 1);
  else if (err == EMBBADCRC)
    why = fmt::format("answers from ROHand node {} fail their CRC ({} tries): wiring, baud rate or termination?",
                      opt_.node_id, opt_.retries + 1);
  else if (err == EMBXSFAIL) {
    // EC04: the hand says why in ROH_SUB_EXCEPTION.
    uint16_t sub = 0;
    std::string sub_text = "sub-exception unreadable";
    if (modbus_read_registers(ctx_, rohand_reg::kSubException, 1, &sub) == 1)
      sub_text = fmt::format("sub-exception {} {}", sub, rohand_sub_exception_name(sub));
    why = fmt::format("ROHand reports EC04 device failure: {}", sub_text);
  } else if (err == EMBXILFUN)
    why = "ROHand reports EC01 illegal function";
  else if (err == EMBXILADD)
    why = "ROHand reports EC02 illegal data address";
  else if (err == EMBXILVAL)
    why = "ROHand reports EC03 illegal data value";
  else
    why = modbus_strerror(err);
  throw Error(port_, fmt::format("{} register {}: {}", what, addr, why));
}

void RoHand::read_registers(int addr, int n, uint16_t* out) {
  int err = 0;
  for (int attempt = 0; attempt <= opt_.retries; ++attempt) {
    ++frames_;
    if (modbus_read_registers(ctx_, addr, n, out) == n) return;
    err = errno;
    if (err != ETIMEDOUT && err != EMBBADCRC) break;  // an exception answer is an answer: no retry
    modbus_flush(ctx_);
  }
  fail("reading", addr, err);
}

void RoHand::write_registers(int addr, int n, const uint16_t* v) {
  int err = 0;
  for (int attempt = 0; attempt <= opt_.retries; ++attempt) {
    ++frames_;
    if (modbus_write_registers(ctx_, addr, n, v) == n) return;
    err = errno;
    if (err != ETIMEDOUT && err != EMBBADCRC) break;
    modbus_flush(ctx_);
  }
  fail("writing", addr, err);
}

RoHandState RoHand::read() {
  constexpr int J = episode::kHandDof;
  RoHandState s;
  uint16_t buf[J];
  read_registers(rohand_reg::kPos, J, s.position.data());
  read_registers(rohand_reg::kAngle, J, buf);
  for (int j = 0; j < J; ++j) s.angle_rad[j] = episode::rohand_angle_to_rad(static_cast<int16_t>(buf[j]));
  read_registers(rohand_reg::kStatus, J, s.status.data());
  read_registers(rohand_reg::kCurrent, J, s.current_ma.data());
  return s;
}

bool RoHand::set_targets(const std::array<double, episode::kHandDof>& rad) {
  std::array<uint16_t, episode::kHandDof> pos;
  for (int j = 0; j < episode::kHandDof; ++j) {
    if (!std::isfinite(rad[j])) throw Error(port_, fmt::format("hand target {} is not finite", j));
    pos[j] = episode::rad_to_rohand_position(rad[j], opt_.ranges[j]);
  }
  if (have_last_ && pos == last_) return false;
  write_registers(rohand_reg::kPosTarget, episode::kHandDof, pos.data());
  last_ = pos;
  have_last_ = true;
  return true;
}

}  // namespace dq::hw
