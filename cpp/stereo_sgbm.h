// Stereo matching with OpenCV (StereoBM as stereo_image_proc, or StereoSGBM), the speckle filter
// and the valid-disparity rectangle, for the ROS-free stereo path. Bound through
// rust/terrain_geometry/src/bridge.rs; the Rust side turns the fixed-point disparities into pixels.
#pragma once
#include <cstdint>
#include "rust/cxx.h"

namespace terrain {
struct SgbmParams;
struct DisparityRect;

// `left`/`right`: 8-bit grey, row-major, `width` x `height`. Writes OpenCV's fixed-point
// disparity of each left pixel (1/16 px; (min_disparity - 1) * 16 where matching found none)
// into `disparity16` (as many).
void opencv_disparity(rust::Slice<const uint8_t> left, rust::Slice<const uint8_t> right, uint32_t width, uint32_t height,
                      const SgbmParams &params, rust::Slice<int16_t> disparity16);

// cv::filterSpeckles on a fixed-point disparity, in place, as StereoBM::compute runs it.
void filter_speckles(rust::Slice<int16_t> disparity16, uint32_t width, uint32_t height, int16_t new_value,
                     int32_t max_speckle_size, int32_t max_diff);

// cv::getValidDisparityROI for a whole-image pair: where StereoBM matches at all.
DisparityRect valid_disparity_rect(uint32_t width, uint32_t height, int32_t min_disparity, int32_t num_disparities,
                                   int32_t block_size);
}  // namespace terrain
