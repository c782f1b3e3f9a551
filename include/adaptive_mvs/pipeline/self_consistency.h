// How well a set of depth maps agrees with itself across views, with no ground truth: each
// keyframe's depth lifted into its window neighbours and compared with theirs (the forward
// error, and the share within 1 / 3 / 10 %), and the share of pixels that at least `min_views`
// neighbours confirm by CheckConsistency. adapt-bag scores the start weights and the adapted
// weights with it over the same bag and keeps the adapted ones only when they agree with
// themselves about as well (JudgeAdaptedWeights; docs/BAG_TOOLS.md).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "adaptive_mvs/fusion/depth_consistency.h"

namespace adaptive_mvs {

struct SelfConsistencyConfig {
  double max_reprojection_px = 1.0;
  double max_relative_depth = 0.01;
  int min_views = 2;  // agreeing neighbours for a pixel to count as confirmed
  int keep = 64;      // keyframes kept for later windows to name as neighbours
};

class SelfConsistencyScore {
 public:
  explicit SelfConsistencyScore(SelfConsistencyConfig config = {}) : config_(config) {}

  // Adds keyframe `id` (depth with its camera and pose; confidence is not used, so that weights
  // are not judged by their own confidence) and scores it against those of `neighbour_ids` that
  // were added before and are still kept. A keyframe with fewer than min_views of them, or no
  // valid depth, is kept for later ones but not scored.
  void Add(int64_t id, const DepthView& view, const std::vector<int64_t>& neighbour_ids);

  // The forward check: each valid pixel lifted into every neighbour that sees it, its depth
  // there against the neighbour's depth at the nearest pixel, |z - d_n| / d_n, averaged over
  // those neighbours. The pixels seen by at least one neighbour, the sum of that error
  // (each pixel's capped at 1), and how many are within 1 %, 3 % and 10 %.
  int64_t seen_pixels() const { return seen_; }
  double mean_error() const { return seen_ > 0 ? error_sum_ / seen_ : 0.0; }
  double within(int i) const { return seen_ > 0 ? static_cast<double>(within_[i]) / seen_ : 0.0; }
  static constexpr double kWithin[3] = {0.01, 0.03, 0.10};

  int64_t keyframes_scored() const { return scored_; }
  int64_t valid_pixels() const { return valid_; }
  int64_t confirmed_pixels() const { return confirmed_; }
  // confirmed / valid over every scored keyframe; 0 when none was scored.
  double fraction() const { return valid_ > 0 ? static_cast<double>(confirmed_) / valid_ : 0.0; }

 private:
  void ForwardCheck(const DepthView& ref, const std::vector<const DepthView*>& neighbours);

  SelfConsistencyConfig config_;
  std::map<int64_t, std::shared_ptr<const DepthView>> kept_;
  int64_t scored_ = 0, valid_ = 0, confirmed_ = 0, seen_ = 0;
  double error_sum_ = 0;
  int64_t within_[3] = {0, 0, 0};
};

// Whether weights adapted on a sequence may replace the start weights, judged over the whole
// sequence by two figures of their depth's agreement across views: the mean forward error must
// fall by at least `min_gain` (relative; 0: it may rise by up to `tolerance`), and the share of
// pixels within 3 % must not fall by more than `tolerance` (negative demands a gain). The first
// catches damage local to some views, which their neighbours contradict, and asks the adapted
// weights for evidence of a gain rather than only for no evidence of damage: weights that
// agree with themselves as well as before may still be worse (docs/RESULTS.md section 3: a
// fr1/xyz segment with one accepted update, AbsRel +1.1 % with the mean error -0.1 %; the demo
// at Adam 5e-4 without the guard, +26 % with +0.2 %). The second catches depth that got
// smoother but less exact, whose gross errors fall while its precise agreement goes (TUM
// adapted without the guard at Adam 5e-4, AbsRel +14 %, mean error -16 %, within 3 % -20 %).
struct SavedWeightsVerdict {
  bool keep_adapted = true;
  double start_error = 0, adapted_error = 0;
  double change = 0;  // adapted / start - 1 of the mean error
  double start_within_3 = 0, adapted_within_3 = 0;
  double within_3_change = 0;  // adapted / start - 1 of the share within 3 %
  double error_limit = 0;      // the largest `change` accepted (-min_gain, or tolerance)
  std::string reason;
};
SavedWeightsVerdict JudgeAdaptedWeights(const SelfConsistencyScore& start,
                                        const SelfConsistencyScore& adapted, double tolerance,
                                        double min_gain = 0.0);

}  // namespace adaptive_mvs
