#include "adaptive_mvs/common/visualization.h"

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

cv::Mat ColorizeDepth(const cv::Mat& depth, double depth_min, double depth_max) {
  CV_Assert(depth.type() == CV_32FC1);
  const double inv_near = 1.0 / std::max(depth_min, 1e-9);
  const double inv_far = 1.0 / std::max(depth_max, depth_min + 1e-9);
  cv::Mat gray(depth.size(), CV_8UC1), valid(depth.size(), CV_8UC1);
  for (int r = 0; r < depth.rows; ++r) {
    for (int c = 0; c < depth.cols; ++c) {
      const float d = depth.at<float>(r, c);
      const bool ok = std::isfinite(d) && d > 0;
      valid.at<uint8_t>(r, c) = ok ? 255 : 0;
      const double t = ok ? (1.0 / d - inv_far) / (inv_near - inv_far) : 0.0;
      gray.at<uint8_t>(r, c) = cv::saturate_cast<uint8_t>(255.0 * std::clamp(t, 0.0, 1.0));
    }
  }
  cv::Mat colour;
  cv::applyColorMap(gray, colour, cv::COLORMAP_TURBO);
  colour.setTo(cv::Scalar(0, 0, 0), valid == 0);
  return colour;
}

cv::Mat ColorizeConfidence(const cv::Mat& confidence) {
  CV_Assert(confidence.type() == CV_32FC1);
  cv::Mat gray;
  confidence.convertTo(gray, CV_8UC1, 255.0);
  cv::Mat colour;
  cv::applyColorMap(gray, colour, cv::COLORMAP_INFERNO);
  return colour;
}

cv::Mat RgbFloatToBgr8(const cv::Mat& rgb) {
  CV_Assert(rgb.type() == CV_32FC3);
  cv::Mat bgr, out;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  bgr.convertTo(out, CV_8UC3, 255.0);
  return out;
}

void WriteImageAtomically(const std::string& path, const cv::Mat& image) {
  WriteWithTemporaryPath(path, [&](const std::string& tmp) { return cv::imwrite(tmp, image); });
}

}  // namespace adaptive_mvs
