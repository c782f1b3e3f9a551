// Pictures for people: colour-mapped depth and confidence, written atomically.
#pragma once

#include <opencv2/core/mat.hpp>
#include <string>

namespace adaptive_mvs {

// CV_32FC1 depth -> CV_8UC3 BGR, colour by inverse depth between depth_min and depth_max (near
// is warm); invalid pixels (<= 0 or non-finite) black.
cv::Mat ColorizeDepth(const cv::Mat& depth, double depth_min, double depth_max);
// CV_32FC1 confidence in [0, 1] -> CV_8UC3 BGR (dark = low).
cv::Mat ColorizeConfidence(const cv::Mat& confidence);
// CV_32FC3 RGB in [0, 1] -> CV_8UC3 BGR for cv::imwrite.
cv::Mat RgbFloatToBgr8(const cv::Mat& rgb);

// cv::imwrite through a temporary file; throws InputError naming `path` on failure.
void WriteImageAtomically(const std::string& path, const cv::Mat& image);

}  // namespace adaptive_mvs
