#include "stereo_sgbm.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "terrain_geometry/src/bridge.rs.h"

namespace terrain {

void sgbm_disparity(rust::Slice<const uint8_t> left, rust::Slice<const uint8_t> right, uint32_t width, uint32_t height,
                    const SgbmParams &p, rust::Slice<float> disparity) {
  const size_t n = static_cast<size_t>(width) * height;
  if (left.size() != n || right.size() != n || disparity.size() != n)
    throw std::invalid_argument("sgbm: image or disparity sizes do not match width x height");
  if (p.num_disparities <= 0 || p.num_disparities % 16 != 0) throw std::invalid_argument("sgbm: num_disparities must be a positive multiple of 16");
  if (p.block_size < 1 || p.block_size % 2 == 0) throw std::invalid_argument("sgbm: block_size must be odd");
  // OpenCV does not write through these headers; const_cast only satisfies the Mat constructor.
  const cv::Mat l(static_cast<int>(height), static_cast<int>(width), CV_8UC1, const_cast<uint8_t *>(left.data()));
  const cv::Mat r(static_cast<int>(height), static_cast<int>(width), CV_8UC1, const_cast<uint8_t *>(right.data()));
  // OpenCV's thread count is process-wide: set when it changes, not every frame. Sequential
  // for 1 (no hand-over to a thread pool), OpenCV's default (every core) for 0.
  static std::atomic<int32_t> applied{-1};
  if (applied.exchange(p.threads) != p.threads) cv::setNumThreads(p.threads == 0 ? -1 : p.threads == 1 ? 0 : p.threads);
  const int b = p.block_size;
  cv::Mat disp16;
  if (p.block_matching) {
    // Plain block matching, as stereo_image_proc does: no smoothness term, so slanted ground
    // is not pulled towards fronto-parallel steps.
    if (b < 5) throw std::invalid_argument("block matching needs block_size >= 5");
    auto bm = cv::StereoBM::create(p.num_disparities, b);
    bm->setMinDisparity(p.min_disparity);
    bm->setUniquenessRatio(p.uniqueness_ratio);
    bm->setSpeckleWindowSize(p.speckle_window_size);
    bm->setSpeckleRange(p.speckle_range);
    bm->setTextureThreshold(10);
    bm->compute(l, r, disp16);
  } else {
    auto sgbm = cv::StereoSGBM::create(p.min_disparity, p.num_disparities, b, 8 * b * b, 32 * b * b, 1, 63, p.uniqueness_ratio,
                                       p.speckle_window_size, p.speckle_range, cv::StereoSGBM::MODE_SGBM);
    sgbm->compute(l, r, disp16);
  }
  // Written through the slice, not pushed onto a rust::Vec: each push_back crosses into Rust
  // twice (length, capacity), which cost as much as the conversion itself.
  if (disp16.type() != CV_16S || disp16.total() != n) throw std::runtime_error("sgbm: OpenCV returned a disparity of another size");
  const float invalid = static_cast<float>(p.min_disparity * 16 - 1);
  float *out = disparity.data();
  for (int y = 0; y < disp16.rows; ++y) {
    const int16_t *row = disp16.ptr<int16_t>(y);
    for (int x = 0; x < disp16.cols; ++x) {
      *out++ = row[x] <= invalid || row[x] <= 0 ? std::numeric_limits<float>::quiet_NaN() : row[x] / 16.0f;
    }
  }
}

}  // namespace terrain
