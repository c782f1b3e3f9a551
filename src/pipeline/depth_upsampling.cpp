#include "adaptive_mvs/pipeline/depth_upsampling.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

bool Valid(float d) { return std::isfinite(d) && d > 0; }

void CheckFactor(int factor) {
  if (factor != 1 && factor != 2 && factor != 4) {
    throw InputError("depth upsampling", "factor must be 1, 2 or 4, not " + std::to_string(factor));
  }
}

}  // namespace

cv::Mat UpsampleBilinear(const cv::Mat& low, int factor) {
  CheckFactor(factor);
  CV_Assert(low.type() == CV_32FC1);
  if (factor == 1) return low.clone();
  cv::Mat out(low.rows * factor, low.cols * factor, CV_32FC1, cv::Scalar(0));
  for (int y = 0; y < out.rows; ++y) {
    const double ly = static_cast<double>(y) / factor;
    const int y0 = static_cast<int>(std::floor(ly));
    const double fy = ly - y0;
    for (int x = 0; x < out.cols; ++x) {
      const double lx = static_cast<double>(x) / factor;
      const int x0 = static_cast<int>(std::floor(lx));
      const double fx = lx - x0;
      double sum = 0, weight = 0;
      for (int dy = 0; dy <= 1; ++dy) {
        for (int dx = 0; dx <= 1; ++dx) {
          const int yy = std::min(y0 + dy, low.rows - 1), xx = std::min(x0 + dx, low.cols - 1);
          const double w = (dy ? fy : 1 - fy) * (dx ? fx : 1 - fx);
          const float d = low.at<float>(yy, xx);
          if (w <= 0 || !Valid(d)) continue;
          sum += w * d;
          weight += w;
        }
      }
      out.at<float>(y, x) = weight > 1e-9 ? static_cast<float>(sum / weight) : 0.f;
    }
  }
  return out;
}

namespace {

// Every step-th pixel of `input` (nearest): CV_32FC3 or CV_32FC1.
cv::Mat SampleEvery(const cv::Mat& input, int step) {
  const int w = input.cols / step, h = input.rows / step;
  cv::Mat out(h, w, input.type());
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (input.type() == CV_32FC3) {
        out.at<cv::Vec3f>(y, x) = input.at<cv::Vec3f>(y * step, x * step);
      } else {
        out.at<float>(y, x) = input.at<float>(y * step, x * step);
      }
    }
  }
  return out;
}

}  // namespace

cv::Mat SampleOnGrid(const cv::Mat& input, int factor) {
  CheckFactor(factor);
  return SampleEvery(input, 4 / factor);
}

int OutputStride(int upsample_factor, int network_stride) {
  CheckFactor(upsample_factor);
  if (network_stride != 2 && network_stride != 4) {
    throw InputError("depth output", "the network's depth grid must have stride 2 or 4, not " +
                                         std::to_string(network_stride));
  }
  return std::min(4 / upsample_factor, network_stride);
}

cv::Mat UpsampleGuided(const cv::Mat& low_depth, const cv::Mat& guide, int factor,
                       double sigma_spatial, double sigma_color, int radius) {
  CheckFactor(factor);
  CV_Assert(low_depth.type() == CV_32FC1 && guide.type() == CV_32FC3);
  const int stride = low_depth.cols > 0 ? guide.cols / low_depth.cols : 0;
  if ((stride != 2 && stride != 4) || guide.cols != stride * low_depth.cols ||
      guide.rows != stride * low_depth.rows || stride % factor != 0) {
    throw InputError("guided depth upsampling",
                     "the guide image must be 4x (or, for the refined depth, 2x) the depth map "
                     "(the network's input size), and the factor must divide that");
  }
  const cv::Mat guide_low = SampleEvery(guide, stride);
  const cv::Mat guide_high = SampleEvery(guide, stride / factor);
  cv::Mat out(low_depth.rows * factor, low_depth.cols * factor, CV_32FC1, cv::Scalar(0));
  const double inv_s = 1.0 / (2 * sigma_spatial * sigma_spatial);
  const double inv_c = 1.0 / (2 * sigma_color * sigma_color);
  for (int y = 0; y < out.rows; ++y) {
    const double ly = static_cast<double>(y) / factor;
    const int cy = static_cast<int>(std::lround(ly));
    for (int x = 0; x < out.cols; ++x) {
      const double lx = static_cast<double>(x) / factor;
      const int cx = static_cast<int>(std::lround(lx));
      const cv::Vec3f g = guide_high.at<cv::Vec3f>(y, x);
      double sum = 0, weight = 0;
      for (int yy = std::max(0, cy - radius); yy <= std::min(low_depth.rows - 1, cy + radius);
           ++yy) {
        for (int xx = std::max(0, cx - radius); xx <= std::min(low_depth.cols - 1, cx + radius);
             ++xx) {
          const float d = low_depth.at<float>(yy, xx);
          if (!Valid(d)) continue;
          const cv::Vec3f diff = g - guide_low.at<cv::Vec3f>(yy, xx);
          const double ds = (yy - ly) * (yy - ly) + (xx - lx) * (xx - lx);
          const double w = std::exp(-ds * inv_s - diff.dot(diff) * inv_c);
          sum += w * d;
          weight += w;
        }
      }
      out.at<float>(y, x) = weight > 1e-12 ? static_cast<float>(sum / weight) : 0.f;
    }
  }
  return out;
}

}  // namespace adaptive_mvs
