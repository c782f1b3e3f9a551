// Depth-map metrics against ground truth, pooled over every valid pixel of every image.
//
//   AbsRel  = mean |p - g| / g            SqRel   = mean (p - g)^2 / g
//   RMSE    = sqrt(mean (p - g)^2)        logRMSE = sqrt(mean (ln p - ln g)^2)
//   MAE     = mean |p - g|                delta<t = % of pixels with max(p/g, g/p) < t
//   within  = % of pixels with |p - g| < each absolute threshold (data units)
// A pixel counts when the ground truth is valid (finite, > 0, inside [min_depth, max_depth],
// and the mask, if given, is non-zero) and the prediction is valid (finite, > 0). Ground-truth
// pixels without a valid prediction lower `coverage`, not the error metrics.
#pragma once

#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

namespace adaptive_mvs {

struct DepthMetricsConfig {
  std::vector<double> abs_thresholds;  // e.g. {0.01, 0.05}: "% within" columns
  double min_depth = 0;                // ground truth outside [min, max] is ignored
  double max_depth = 0;                // 0 = no upper limit
  void Validate() const;               // throws InputError("depth metrics config", ...)
};

struct DepthMetrics {
  long long gt_pixels = 0;  // valid ground-truth pixels
  long long pixels = 0;     // ... that also have a valid prediction (the metrics' support)
  double coverage = 0;      // pixels / gt_pixels
  double abs_rel = 0, sq_rel = 0, rmse = 0, log_rmse = 0, mae = 0;
  double delta_105 = 0, delta_110 = 0, delta_125 = 0;  // fractions in [0, 1]
  std::vector<double> within;                          // fractions, one per abs threshold
};

// Sums that combine across images; Result() turns them into metrics. Not thread-safe.
class DepthMetricsAccumulator {
 public:
  explicit DepthMetricsAccumulator(DepthMetricsConfig config = {});
  // pred and gt: CV_32FC1 of the same size; mask: empty or CV_8UC1 of that size.
  // Throws InputError(source, ...) for types or sizes that do not match.
  void Add(const cv::Mat& pred, const cv::Mat& gt, const cv::Mat& mask = cv::Mat(),
           const std::string& source = "");
  // Adds the sums of `other`, whose config must have the same absolute thresholds.
  void Merge(const DepthMetricsAccumulator& other);
  DepthMetrics Result() const;
  const DepthMetricsConfig& config() const { return config_; }

 private:
  DepthMetricsConfig config_;
  long long gt_pixels_ = 0, pixels_ = 0;
  double abs_rel_ = 0, sq_rel_ = 0, sq_ = 0, log_sq_ = 0, abs_ = 0;
  long long d105_ = 0, d110_ = 0, d125_ = 0;
  std::vector<long long> within_;
};

// Convenience: the metrics of one image pair.
DepthMetrics ComputeDepthMetrics(const cv::Mat& pred, const cv::Mat& gt,
                                 const cv::Mat& mask = cv::Mat(),
                                 const DepthMetricsConfig& config = {});

// Reads a depth map: .pfm (single channel, values as stored) or a 16-bit .png whose values are
// multiplied by `png_scale` (0.001: millimetres to metres; 0 stays 0 = invalid).
// Throws InputError naming the file for other types / channel counts.
cv::Mat ReadDepthFile(const std::string& path, double png_scale = 0.001);

// Resamples `depth` to `size` with nearest neighbour (cv::INTER_NEAREST): downsampling by an
// integer k picks pixel k * j, matching PinholeCamera::ScaledForStride.
cv::Mat ResampleDepthNearest(const cv::Mat& depth, cv::Size size);

}  // namespace adaptive_mvs
