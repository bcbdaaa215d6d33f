// deploy: the cameras a policy was trained on against the cameras it runs with.
//
// A policy sees the world through its training cameras' geometry: a different resolution,
// other intrinsics or a moved camera change the cloud it gets (and so its actions) without any
// error. `dq deploy` and `dq eval` therefore run the simulated cameras at the trained
// resolution unless told otherwise, and warn when the live cameras differ.
#pragma once
#include <string>
#include <vector>

#include "data_formats/episode.h"

namespace dq::deploy {

struct Resolution {
  int width = 320, height = 240;
  bool trained = false;  // taken from the training data (else explicit or the fallback)
};

// The camera resolution to run with: explicit values (> 0) win, each on its own; otherwise the
// first trained camera's; otherwise (a run that predates the record) 320x240.
Resolution camera_resolution(const std::vector<episode::CameraInfo>& trained, int width = 0, int height = 0);

// What differs between the trained and the live cameras, matched by name, one entry per camera
// that differs ("global_left: resolution 80x60 (trained 64x48), intrinsics K (fx 70.00 vs
// 56.00, ...)"): resolution, intrinsics K (an entry differing by more than 1e-6 relative),
// extrinsics base_T_cam (more than 1 mm or 0.1 degrees), a camera on one side only. Empty when
// they agree, and when `trained` is empty (nothing recorded to compare with).
std::vector<std::string> camera_differences(const std::vector<episode::CameraInfo>& trained,
                                            const std::vector<episode::CameraInfo>& live);

// The differences as one warning line's text ("" when none).
std::string camera_warning(const std::vector<std::string>& differences, const std::string& ckpt);

}  // namespace dq::deploy
