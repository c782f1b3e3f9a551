#include "adaptive_mvs/eval/plane_sweep_stereo.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

MatchingCost ParseMatchingCost(const std::string& name, const std::string& option) {
  if (name == "zncc") return MatchingCost::kZncc;
  if (name == "sad") return MatchingCost::kSad;
  throw InputError(option, "unknown matching cost '" + name + "' (use zncc or sad)");
}

void PlaneSweepConfig::Validate() const {
  if (window < 3 || window % 2 == 0) {
    throw InputError("plane sweep", "window must be odd and >= 3, not " + std::to_string(window));
  }
  if (!(min_texture >= 0)) throw InputError("plane sweep", "min_texture must be >= 0");
}

namespace {

cv::Mat Grey(const cv::Mat& rgb) {
  cv::Mat g;
  cv::cvtColor(rgb, g, cv::COLOR_RGB2GRAY);
  return g;
}

cv::Mat Box(const cv::Mat& m, int w) {
  cv::Mat out;
  cv::boxFilter(m, out, CV_32F, cv::Size(w, w), cv::Point(-1, -1), true, cv::BORDER_REFLECT);
  return out;
}

// Sets OpenCV's process-wide thread count for its lifetime (n > 0; else leaves it) and gives
// the previous one back.
struct ThreadCount {
  int previous = cv::getNumThreads();
  explicit ThreadCount(int n) {
    if (n > 0) cv::setNumThreads(n);
  }
  ~ThreadCount() { cv::setNumThreads(previous); }
};

void CheckWindowFits(const std::string& name, int w, const cv::Size& size) {
  // A source counts only where its whole window is inside the image: a window as large as
  // the image leaves no pixel to match, and every depth would be 0.
  if (w > std::min(size.width, size.height) / 2) {
    throw InputError(name, "plane-sweep window " + std::to_string(w) +
                               " is too large for "
                               "the " +
                               std::to_string(size.width) + "x" + std::to_string(size.height) +
                               " image (at most half its "
                               "smaller side, " +
                               std::to_string(std::min(size.width, size.height) / 2) +
                               "; 5 to 11 is usual)");
  }
}

// The source image (grey for ZNCC) warped into the reference through the plane z = d of the
// reference camera, and where it lands inside the source (1) or not (0).
void WarpToPlane(const ViewData& src, const ViewData& ref, const Eigen::Matrix3d& Kr_inv, double d,
                 bool zncc, cv::Mat* warped, cv::Mat* valid) {
  const cv::Size size = ref.image.size();
  // Plane z = d in the reference camera: x_src ~ K_s (R + t n^T / d) K_r^-1 x_ref.
  const Eigen::Isometry3d T_src_ref = src.T_world_cam.inverse() * ref.T_world_cam;
  const Eigen::Matrix3d H =
      src.camera.K() *
      (T_src_ref.linear() + T_src_ref.translation() * Eigen::RowVector3d(0, 0, 1.0 / d)) * Kr_inv;
  cv::Mat Hcv;
  cv::eigen2cv(H, Hcv);
  const cv::Mat s_img = zncc ? Grey(src.image) : src.image;
  cv::warpPerspective(s_img, *warped, Hcv, size, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                      cv::BORDER_CONSTANT, cv::Scalar::all(0));
  cv::warpPerspective(cv::Mat(src.image.size(), CV_32FC1, cv::Scalar(1)), *valid, Hcv, size,
                      cv::INTER_NEAREST | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, cv::Scalar(0));
}

// 1 - ZNCC of the reference (grey r, window means mu_r and variances var_r) and the warped
// source over w x w windows, in [0, 2].
cv::Mat ZnccCost(const cv::Mat& r, const cv::Mat& mu_r, const cv::Mat& var_r, const cv::Mat& warped,
                 int w) {
  const cv::Mat mu_s = Box(warped, w);
  const cv::Mat var_s = Box(warped.mul(warped), w) - mu_s.mul(mu_s);
  const cv::Mat cov = Box(r.mul(warped), w) - mu_r.mul(mu_s);
  cv::Mat denom;
  cv::sqrt(cv::max(var_r, 0).mul(cv::max(var_s, 0)) + 1e-8, denom);
  return 1.0 - cov / denom;  // in [0, 2]
}

// Mean absolute difference of the colour images over w x w windows (channels averaged).
cv::Mat SadCost(const cv::Mat& r, const cv::Mat& warped, int w) {
  cv::Mat diff;
  cv::absdiff(r, warped, diff);
  cv::Mat grey_diff;
  cv::transform(diff, grey_diff, cv::Matx13f(1.f / 3, 1.f / 3, 1.f / 3));
  return Box(grey_diff, w);
}

}  // namespace

PlaneSweepResult PlaneSweepStereo(const MultiViewSample& sample, const PlaneSweepConfig& config) {
  config.Validate();
  if (sample.depth_hypotheses.empty()) throw InputError(sample.name, "no depth hypotheses");
  if (sample.num_sources() < 1) throw InputError(sample.name, "plane sweep needs >= 1 source");
  // OpenCV's thread count is process-wide: set for this call only, then given back.
  const ThreadCount thread_count(config.num_threads);
  const ViewData& ref = sample.reference();
  const int w = config.window;
  const cv::Size size = ref.image.size();
  CheckWindowFits(sample.name, w, size);
  const bool zncc = config.cost == MatchingCost::kZncc;

  // Reference window statistics, shared by every hypothesis.
  const cv::Mat r = zncc ? Grey(ref.image) : ref.image;
  cv::Mat mu_r, var_r;
  if (zncc) {
    mu_r = Box(r, w);
    var_r = Box(r.mul(r), w) - mu_r.mul(mu_r);
  }
  const Eigen::Matrix3d Kr_inv = ref.camera.Kinv();

  cv::Mat best_cost(size, CV_32FC1, cv::Scalar(std::numeric_limits<float>::infinity()));
  cv::Mat best_depth(size, CV_32FC1, cv::Scalar(0));
  cv::Mat cost_sum(size, CV_32FC1), count(size, CV_32FC1);
  for (double d : sample.depth_hypotheses) {
    cost_sum.setTo(0);
    count.setTo(0);
    for (int v = 1; v < static_cast<int>(sample.views.size()); ++v) {
      const ViewData& src = sample.views[v];
      cv::Mat warped, valid;
      WarpToPlane(src, ref, Kr_inv, d, zncc, &warped, &valid);
      const cv::Mat cost = zncc ? ZnccCost(r, mu_r, var_r, warped, w) : SadCost(r, warped, w);
      // A source counts only where its whole window is inside the image.
      const cv::Mat inside = Box(valid, w) > 0.999f;
      cv::add(cost_sum, cost, cost_sum, inside);
      cv::add(count, 1.0, count, inside);
    }
    cv::Mat mean_cost;
    cv::divide(cost_sum, cv::max(count, 1.0), mean_cost);
    const cv::Mat better = (mean_cost < best_cost) & (count > 0);
    mean_cost.copyTo(best_cost, better);
    best_depth.setTo(d, better);
  }
  PlaneSweepResult result;
  result.depth = best_depth;
  cv::Mat confidence = zncc ? 1.0 - best_cost * 0.5 : 1.0 - best_cost;
  confidence.setTo(0, best_depth <= 0);
  if (zncc && config.min_texture > 0) {
    cv::Mat flat = var_r < config.min_texture * config.min_texture;
    result.depth.setTo(0, flat);
    confidence.setTo(0, flat);
  }
  result.confidence = cv::min(cv::max(confidence, 0.0), 1.0);
  return result;
}

}  // namespace adaptive_mvs
