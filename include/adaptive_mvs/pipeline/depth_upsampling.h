// Upsampling of the network's depth towards its input size.
//
// The depth grid is the stride grid of the feature net: low-resolution pixel j sits on input
// pixel 4 j (PinholeCamera::ScaledForStride(4)); the refinement's (model/refine_net.h) on 2 j.
// A map of stride s upsampled by f has pixel k on input pixel (s / f) k, so the result's camera
// is ScaledForStride(s / f) of the input camera, and k samples the low-resolution map at k / f.
#pragma once

#include <opencv2/core/mat.hpp>

namespace adaptive_mvs {

// Bilinear: CV_32FC1 [h,w] -> [f h, f w]. Invalid (<= 0 / non-finite) low-resolution depths
// are left out of the interpolation (the remaining weights renormalised); a pixel with none
// valid is 0.
cv::Mat UpsampleBilinear(const cv::Mat& low, int factor);

// Joint bilateral upsampling guided by the reference image: each output pixel averages the
// low-resolution depths within `radius` low-res pixels, weighted by their distance
// (sigma_spatial, low-res pixels) and by the colour difference between the guide at the output
// pixel and at the low-res pixel (sigma_color, RGB in [0, 1]). Depth edges then follow image
// edges instead of being blurred across them. `guide` is CV_32FC3 at the network's input size:
// s w x s h for a map of stride s (4, or 2 for the refined depth), and f must divide s.
cv::Mat UpsampleGuided(const cv::Mat& low_depth, const cv::Mat& guide, int factor,
                       double sigma_spatial = 1.0, double sigma_color = 0.1, int radius = 2);

// The input image sampled on the grid of a map `factor` times the depth grid: pixel k takes
// input pixel (4 / factor) k. CV_32FC3 -> CV_32FC3 (or CV_32FC1 -> CV_32FC1, nearest).
cv::Mat SampleOnGrid(const cv::Mat& input, int factor);

// The stride of the published map: the configured one, 4 / upsample_factor (1, 2 or 4), but
// never coarser than the network's own grid (`network_stride`: 4, or 2 with the refinement),
// so that upsample_factor 1 means "the network's grid" for either model.
int OutputStride(int upsample_factor, int network_stride);

}  // namespace adaptive_mvs
