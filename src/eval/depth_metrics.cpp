#include "adaptive_mvs/eval/depth_metrics.h"

#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/pfm.h"

namespace adaptive_mvs {
namespace {

std::string SizeText(const cv::Mat& m) {
  return std::to_string(m.cols) + "x" + std::to_string(m.rows);
}

}  // namespace

void DepthMetricsConfig::Validate() const {
  const std::string src = "depth metrics config";
  for (double t : abs_thresholds) {
    if (!(t > 0) || !std::isfinite(t)) {
      throw InputError(src, "absolute thresholds must be > 0, got " + std::to_string(t));
    }
  }
  if (!(min_depth >= 0) || !(max_depth >= 0) || (max_depth > 0 && max_depth <= min_depth)) {
    throw InputError(src, "need 0 <= min_depth < max_depth (max_depth 0 = no limit), got " +
                              std::to_string(min_depth) + " and " + std::to_string(max_depth));
  }
}

DepthMetricsAccumulator::DepthMetricsAccumulator(DepthMetricsConfig config)
    : config_(std::move(config)), within_(config_.abs_thresholds.size(), 0) {
  config_.Validate();
}

void DepthMetricsAccumulator::Add(const cv::Mat& pred, const cv::Mat& gt, const cv::Mat& mask,
                                  const std::string& source) {
  if (pred.type() != CV_32FC1 || gt.type() != CV_32FC1) {
    throw InputError(source, "prediction and ground truth must be single-channel float depth");
  }
  if (pred.size() != gt.size()) {
    throw InputError(source, "prediction is " + SizeText(pred) + ", ground truth " + SizeText(gt) +
                                 "; resample one of them first");
  }
  if (!mask.empty() && (mask.type() != CV_8UC1 || mask.size() != gt.size())) {
    throw InputError(
        source, "mask must be 8-bit single-channel " + SizeText(gt) + ", got " + SizeText(mask));
  }
  const double max_depth = config_.max_depth > 0 ? config_.max_depth : HUGE_VAL;
  for (int r = 0; r < gt.rows; ++r) {
    const float* p = pred.ptr<float>(r);
    const float* g = gt.ptr<float>(r);
    const uint8_t* m = mask.empty() ? nullptr : mask.ptr<uint8_t>(r);
    for (int c = 0; c < gt.cols; ++c) {
      const double gv = g[c];
      if (!(gv > 0) || !std::isfinite(gv) || gv < config_.min_depth || gv > max_depth) continue;
      if (m && m[c] == 0) continue;
      ++gt_pixels_;
      const double pv = p[c];
      if (!(pv > 0) || !std::isfinite(pv)) continue;
      ++pixels_;
      const double e = pv - gv;
      abs_rel_ += std::abs(e) / gv;
      sq_rel_ += e * e / gv;
      sq_ += e * e;
      abs_ += std::abs(e);
      const double l = std::log(pv) - std::log(gv);
      log_sq_ += l * l;
      const double ratio = std::max(pv / gv, gv / pv);
      d105_ += ratio < 1.05;
      d110_ += ratio < 1.10;
      d125_ += ratio < 1.25;
      for (size_t k = 0; k < within_.size(); ++k) {
        within_[k] += std::abs(e) < config_.abs_thresholds[k];
      }
    }
  }
}

void DepthMetricsAccumulator::Merge(const DepthMetricsAccumulator& other) {
  if (other.within_.size() != within_.size()) {
    throw InputError("depth metrics", "cannot merge metrics with " +
                                          std::to_string(other.within_.size()) +
                                          " absolute thresholds into metrics with " +
                                          std::to_string(within_.size()));
  }
  gt_pixels_ += other.gt_pixels_;
  pixels_ += other.pixels_;
  abs_rel_ += other.abs_rel_;
  sq_rel_ += other.sq_rel_;
  sq_ += other.sq_;
  log_sq_ += other.log_sq_;
  abs_ += other.abs_;
  d105_ += other.d105_;
  d110_ += other.d110_;
  d125_ += other.d125_;
  for (size_t i = 0; i < within_.size(); ++i) within_[i] += other.within_[i];
}

DepthMetrics DepthMetricsAccumulator::Result() const {
  DepthMetrics m;
  m.gt_pixels = gt_pixels_;
  m.pixels = pixels_;
  m.within.assign(within_.size(), 0.0);
  if (gt_pixels_ > 0) m.coverage = static_cast<double>(pixels_) / gt_pixels_;
  if (pixels_ == 0) return m;
  const double n = static_cast<double>(pixels_);
  m.abs_rel = abs_rel_ / n;
  m.sq_rel = sq_rel_ / n;
  m.rmse = std::sqrt(sq_ / n);
  m.log_rmse = std::sqrt(log_sq_ / n);
  m.mae = abs_ / n;
  m.delta_105 = d105_ / n;
  m.delta_110 = d110_ / n;
  m.delta_125 = d125_ / n;
  for (size_t k = 0; k < within_.size(); ++k) m.within[k] = within_[k] / n;
  return m;
}

DepthMetrics ComputeDepthMetrics(const cv::Mat& pred, const cv::Mat& gt, const cv::Mat& mask,
                                 const DepthMetricsConfig& config) {
  DepthMetricsAccumulator acc(config);
  acc.Add(pred, gt, mask);
  return acc.Result();
}

cv::Mat ReadDepthFile(const std::string& path, double png_scale) {
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext == ".pfm" || ext == ".PFM") {
    cv::Mat d = ReadPfm(path);
    if (d.channels() != 1) {
      throw InputError(path, "depth PFM has 3 channels; expected a single-channel 'Pf' file");
    }
    return d;
  }
  if (ext == ".png" || ext == ".PNG") {
    const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
    if (raw.empty()) throw InputError(path, "cannot read PNG (missing or corrupt)");
    if (raw.type() != CV_16UC1) {
      throw InputError(path,
                       "depth PNG must be 16-bit single-channel (millimetres), this one has " +
                           std::to_string(raw.channels()) + " channel(s) of " +
                           std::to_string(8 * raw.elemSize1()) + " bits");
    }
    cv::Mat d;
    raw.convertTo(d, CV_32FC1, png_scale);
    return d;
  }
  throw InputError(path, "unknown depth file type '" + ext + "'; use .pfm or 16-bit .png");
}

cv::Mat ResampleDepthNearest(const cv::Mat& depth, cv::Size size) {
  if (depth.size() == size) return depth;
  cv::Mat out;
  cv::resize(depth, out, size, 0, 0, cv::INTER_NEAREST);
  return out;
}

}  // namespace adaptive_mvs
