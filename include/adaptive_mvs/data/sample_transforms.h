// Resizing and cropping MultiViewSamples with the cameras kept right.
//
// Images are resampled with area / linear interpolation; GT depth and mask with nearest
// neighbour (interpolating depth across an edge invents surfaces that are not there), on the
// same pixel-centre mapping as PinholeCamera::Resized. A GT depth at lower resolution than the
// reference image keeps its ratio to it.
#pragma once

#include <opencv2/core/mat.hpp>

#include "adaptive_mvs/data/multi_view_sample.h"

namespace adaptive_mvs {

// Nearest-neighbour resampling where target pixel centre u' samples source pixel
// floor((u' + 0.5) * w / w'), the mapping of PinholeCamera::Resized.
cv::Mat ResizeNearest(const cv::Mat& image, int width, int height);

// Every view to exactly width x height (K scaled per axis); GT resized by the same factors as
// the reference image. Throws InputError for a non-positive size.
MultiViewSample ResizeSample(const MultiViewSample& sample, int width, int height);

// The same rectangle (reference-image pixels, top-left x0, y0) cut from every view. All views
// must contain it. A lower-resolution GT is cut at the matching place, which must fall on its
// pixel grid (x0, y0, width, height multiples of the resolution ratio); InputError otherwise.
MultiViewSample CropSample(const MultiViewSample& sample, int x0, int y0, int width, int height);

struct NetworkSizeConfig {
  int max_width = 0;  // scale down (never up) so the reference fits; 0 = no limit
  int max_height = 0;
  int multiple = 32;  // then centre-crop both sides down to multiples of this
};

// Scales every view to the reference's scaled size, then centre-crops to multiples of
// `multiple` (offsets kept on the GT's pixel grid). Throws InputError if the result would be
// empty.
MultiViewSample MakeNetworkCompatible(const MultiViewSample& sample,
                                      const NetworkSizeConfig& config = {});

}  // namespace adaptive_mvs
