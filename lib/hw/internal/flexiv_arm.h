// Internal: the Flexiv arm through the Flexiv RDK 1.x, built only when CMake finds flexiv_rdk.
#pragma once
#include <memory>
#include <string>

#include "hw/arm.h"

namespace dq::hw::internal {

std::unique_ptr<Arm> make_flexiv_arm(const DeviceSpec& spec, const std::string& rig_path);

}  // namespace dq::hw::internal
