// Internal: the RealSense camera (librealsense2), built only when CMake finds realsense2.
#pragma once
#include <memory>
#include <string>

#include "hw/camera.h"

namespace dq::hw::internal {

std::unique_ptr<Camera> make_realsense_camera(const CameraSpec& spec, const std::string& rig_path);

}  // namespace dq::hw::internal
