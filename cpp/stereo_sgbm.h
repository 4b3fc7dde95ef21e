// Disparity from a rectified stereo pair with OpenCV's semi-global block matching, for the
// offline tools that work on image pairs without ROS. Bound through rust/terrain_geometry/src/bridge.rs.
#pragma once
#include <cstdint>
#include "rust/cxx.h"

namespace terrain {
struct SgbmParams;

// `left`/`right`: 8-bit grey, row-major, `width` x `height`. Writes the disparity [px] of each
// left pixel into `disparity` (as many), NaN where matching found none.
void sgbm_disparity(rust::Slice<const uint8_t> left, rust::Slice<const uint8_t> right, uint32_t width, uint32_t height,
                    const SgbmParams &params, rust::Slice<float> disparity);
}  // namespace terrain
