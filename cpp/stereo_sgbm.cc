#include "stereo_sgbm.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <atomic>
#include <stdexcept>

#include "terrain_geometry/src/bridge.rs.h"

namespace terrain {

void opencv_disparity(rust::Slice<const uint8_t> left, rust::Slice<const uint8_t> right, uint32_t width, uint32_t height,
                      const SgbmParams &p, rust::Slice<int16_t> disparity16) {
  const size_t n = static_cast<size_t>(width) * height;
  if (left.size() != n || right.size() != n || disparity16.size() != n)
    throw std::invalid_argument("stereo: image or disparity sizes do not match width x height");
  if (p.num_disparities <= 0 || p.num_disparities % 16 != 0) throw std::invalid_argument("stereo: num_disparities must be a positive multiple of 16");
  if (p.block_size < 1 || p.block_size % 2 == 0) throw std::invalid_argument("stereo: block_size must be odd");
  // OpenCV does not write through these headers; const_cast only satisfies the Mat constructor.
  const cv::Mat l(static_cast<int>(height), static_cast<int>(width), CV_8UC1, const_cast<uint8_t *>(left.data()));
  const cv::Mat r(static_cast<int>(height), static_cast<int>(width), CV_8UC1, const_cast<uint8_t *>(right.data()));
  // OpenCV's thread count is process-wide: set when it changes, not every frame. Sequential
  // for 1 (no hand-over to a thread pool), OpenCV's default (every core) for 0.
  static std::atomic<int32_t> applied{-1};
  if (applied.exchange(p.threads) != p.threads) cv::setNumThreads(p.threads == 0 ? -1 : p.threads == 1 ? 0 : p.threads);
  const int b = p.block_size;
  // Written straight into the caller's buffer: OpenCV keeps a CV_16S output of the right size.
  cv::Mat disp16(static_cast<int>(height), static_cast<int>(width), CV_16S, disparity16.data());
  if (p.block_matching) {
    // Plain block matching, as stereo_image_proc does: no smoothness term, so slanted ground
    // is not pulled towards fronto-parallel steps.
    if (b < 5) throw std::invalid_argument("block matching needs block_size >= 5");
    auto bm = cv::StereoBM::create(p.num_disparities, b);
    bm->setMinDisparity(p.min_disparity);
    bm->setPreFilterCap(p.prefilter_cap);
    bm->setUniquenessRatio(p.uniqueness_ratio);
    bm->setSpeckleWindowSize(p.speckle_window_size);
    bm->setSpeckleRange(p.speckle_range);
    bm->setTextureThreshold(p.texture_threshold);
    bm->compute(l, r, disp16);
  } else {
    auto sgbm = cv::StereoSGBM::create(p.min_disparity, p.num_disparities, b, p.p1_per_px * b * b, p.p2_per_px * b * b, 1, 63, p.uniqueness_ratio,
                                       p.speckle_window_size, p.speckle_range, cv::StereoSGBM::MODE_SGBM_3WAY);
    sgbm->compute(l, r, disp16);
  }
  if (disp16.type() != CV_16S || disp16.total() != n || disp16.data != reinterpret_cast<uchar *>(disparity16.data()))
    throw std::runtime_error("stereo: OpenCV returned a disparity of another size or type");
}

void filter_speckles(rust::Slice<int16_t> disparity16, uint32_t width, uint32_t height, int16_t new_value,
                     int32_t max_speckle_size, int32_t max_diff) {
  if (disparity16.size() != static_cast<size_t>(width) * height)
    throw std::invalid_argument("speckles: disparity size does not match width x height");
  cv::Mat d(static_cast<int>(height), static_cast<int>(width), CV_16S, disparity16.data());
  cv::filterSpeckles(d, new_value, max_speckle_size, max_diff);
}

DisparityRect valid_disparity_rect(uint32_t width, uint32_t height, int32_t min_disparity, int32_t num_disparities,
                                   int32_t block_size) {
  const cv::Rect whole(0, 0, static_cast<int>(width), static_cast<int>(height));
  const cv::Rect r = cv::getValidDisparityROI(whole, whole, min_disparity, num_disparities, block_size);
  return DisparityRect{r.x, r.y, r.width, r.height};
}

}  // namespace terrain
