// Classical plane-sweep stereo, the floor every learned result is compared with: each source
// image is warped into the reference through the homography of every fronto-parallel depth
// hypothesis, a window matching cost (ZNCC or SAD) is averaged over the sources that see the
// pixel, and the depth of the lowest cost wins (winner-take-all). No training, no smoothing.
#pragma once

#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/data/multi_view_sample.h"

namespace adaptive_mvs {

enum class MatchingCost {
  kZncc,  // 1 - zero-mean normalised cross-correlation of grey values (gain/offset invariant)
  kSad,   // mean absolute difference of RGB values
};
// "zncc" / "sad"; throws InputError(option, ...) otherwise.
MatchingCost ParseMatchingCost(const std::string& name, const std::string& option);

struct PlaneSweepConfig {
  MatchingCost cost = MatchingCost::kZncc;
  int window = 7;  // odd window side (pixels of the reference image)
  // ZNCC of nearly uniform windows is noise: pixels whose reference window has a grey-value
  // standard deviation below this (0..1 scale) get no depth.
  double min_texture = 0.01;
  int num_threads = 0;  // OpenCV threads during the call (0 = as they are); restored after
  void Validate() const;
};

struct PlaneSweepResult {
  cv::Mat depth;       // CV_32FC1 at the reference image's size; 0 = no source saw the pixel
  cv::Mat confidence;  // CV_32FC1 in [0, 1]: ZNCC of the winner mapped to [0, 1]; SAD: 1 - cost
};

// Over sample.depth_hypotheses and every source of `sample` (images CV_32FC3 in [0, 1]).
// Throws InputError naming the sample for missing hypotheses or sources.
PlaneSweepResult PlaneSweepStereo(const MultiViewSample& sample, const PlaneSweepConfig& config);

}  // namespace adaptive_mvs
