// The check adapt-bag makes of the weights it saves: depth that agrees across views scores
// better than the same depth damaged on a few views, with no ground truth involved.
#include "adaptive_mvs/pipeline/self_consistency.h"

#include <gtest/gtest.h>

#include <functional>
#include <opencv2/core.hpp>

#include "adaptive_mvs/synthetic/scene_renderer.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

// The rendered depth of a small turntable scan, each view with its two previous ones as window
// neighbours; `damage(view id, depth)` may change a view's depth first.
SelfConsistencyScore Score(const SyntheticSequence& seq, const std::vector<cv::Mat>& depths,
                           const std::function<void(int, cv::Mat&)>& damage = {}) {
  SelfConsistencyScore score;
  for (int i = 0; i < static_cast<int>(depths.size()); ++i) {
    DepthView v;
    v.id = i;
    v.depth = depths[static_cast<size_t>(i)].clone();
    if (damage) damage(i, v.depth);
    v.camera = seq.camera;
    v.T_world_cam = seq.T_world_cam[static_cast<size_t>(i)];
    std::vector<int64_t> neighbours;
    for (int n = std::max(0, i - 2); n < i; ++n) neighbours.push_back(n);
    score.Add(i, v, neighbours);
  }
  return score;
}

// The rendered depth of the first 8 views of an orbit of 48 (7.5 degrees apart).
std::vector<cv::Mat> FirstDepths(const SyntheticSequence& seq) {
  SceneRenderer renderer(seq.scene);
  std::vector<cv::Mat> depths;
  for (int i = 0; i < 8; ++i) {
    depths.push_back(renderer.Render(seq.camera, seq.T_world_cam[static_cast<size_t>(i)]).depth);
  }
  return depths;
}

TEST(SelfConsistencyTest, DamagedViewsDisagreeMoreAndFailTheCheck) {
  const SyntheticSequence seq = test::RenderSmallScan({"object-turntable", 48, 96, 80});
  const std::vector<cv::Mat> depths = FirstDepths(seq);

  const SelfConsistencyScore exact = Score(seq, depths);
  EXPECT_EQ(exact.keyframes_scored(), 6);  // views 2..7 have two neighbours
  ASSERT_GT(exact.seen_pixels(), 1000);
  // Rendered depth agrees with itself up to occlusions and the nearest-pixel lookup.
  EXPECT_GT(exact.within(2), 0.8);
  EXPECT_LT(exact.mean_error(), 0.1);

  // Two views 15 % too far in their right half: local damage, the scale elsewhere unchanged.
  auto damage = [](int id, cv::Mat& d) {
    if (id != 3 && id != 6) return;
    d(cv::Rect(d.cols / 2, 0, d.cols - d.cols / 2, d.rows)) *= 1.15;
  };
  const SelfConsistencyScore damaged = Score(seq, depths, damage);
  EXPECT_GT(damaged.mean_error(), exact.mean_error() * 1.2);
  EXPECT_LT(damaged.within(1), exact.within(1));

  const SavedWeightsVerdict worse = JudgeAdaptedWeights(exact, damaged, 0.01);
  EXPECT_FALSE(worse.keep_adapted) << worse.reason;
  EXPECT_GT(worse.change, 0.2);
  EXPECT_NE(worse.reason.find("against the start weights'"), std::string::npos);
  const SavedWeightsVerdict better = JudgeAdaptedWeights(damaged, exact, 0.01);
  EXPECT_TRUE(better.keep_adapted) << better.reason;
  // The same depth passes at the tolerance 0 and fails when a gain is demanded.
  EXPECT_TRUE(JudgeAdaptedWeights(exact, exact, 0.0).keep_adapted);
  EXPECT_FALSE(JudgeAdaptedWeights(exact, exact, -0.05).keep_adapted);
  // A gain needed (min_gain): depth that agrees as well as before is not enough, while the
  // repair of the damage (its mean disagreement down by far more than 1 %) is.
  const SavedWeightsVerdict same = JudgeAdaptedWeights(exact, exact, 0.05, 0.01);
  EXPECT_FALSE(same.keep_adapted) << same.reason;
  EXPECT_DOUBLE_EQ(same.error_limit, -0.01);
  EXPECT_NE(same.reason.find("not the gain needed"), std::string::npos) << same.reason;
  EXPECT_NE(same.reason.find("gain needed 1 %"), std::string::npos) << same.reason;
  const SavedWeightsVerdict repaired = JudgeAdaptedWeights(damaged, exact, 0.05, 0.01);
  EXPECT_TRUE(repaired.keep_adapted) << repaired.reason;
  EXPECT_LT(repaired.change, -0.01);
  // The damaged depth against itself: kept when no gain is needed, not when one is.
  EXPECT_FALSE(JudgeAdaptedWeights(damaged, damaged, 0.05, 0.01).keep_adapted);
  EXPECT_TRUE(JudgeAdaptedWeights(damaged, damaged, 0.05, 0.0).keep_adapted);
  // Nothing to check against: kept, and said so.
  const SavedWeightsVerdict unchecked = JudgeAdaptedWeights({}, exact, 0.01);
  EXPECT_TRUE(unchecked.keep_adapted);
  EXPECT_NE(unchecked.reason.find("unchecked"), std::string::npos);
  // Adapted weights that publish no checkable depth where the start weights did: rejected.
  const SelfConsistencyScore none = Score(seq, depths, [](int, cv::Mat& d) { d.setTo(0.0f); });
  EXPECT_EQ(none.seen_pixels(), 0);
  const SavedWeightsVerdict empty = JudgeAdaptedWeights(exact, none, 0.01);
  EXPECT_FALSE(empty.keep_adapted);
  EXPECT_NE(empty.reason.find("published no depth"), std::string::npos) << empty.reason;
}

// Depth that lost its gross errors but became less exact everywhere (the pattern of weights
// smoothed by the photometric loss) has the lower mean error and still fails, by its share
// within 3 %.
TEST(SelfConsistencyTest, SmootherButLessExactDepthFailsByItsShareWithinThreePercent) {
  const SyntheticSequence seq = test::RenderSmallScan({"object-turntable", 48, 96, 80});
  const std::vector<cv::Mat> depths = FirstDepths(seq);
  // Start: exact, but a band of every view 3x too far (gross errors).
  auto gross = [](int, cv::Mat& d) { d(cv::Rect(0, 0, d.cols / 3, d.rows)) *= 3.0; };
  // Adapted: no gross errors, every pixel off by up to +-6 % (a fixed pattern per view).
  auto inexact = [](int id, cv::Mat& d) {
    cv::Mat noise(d.size(), CV_32FC1);
    cv::RNG rng(static_cast<uint64_t>(100 + id));
    rng.fill(noise, cv::RNG::UNIFORM, -0.06, 0.06);
    d = d.mul(1 + noise);
  };
  const SelfConsistencyScore start = Score(seq, depths, gross);
  const SelfConsistencyScore adapted = Score(seq, depths, inexact);
  ASSERT_LT(adapted.mean_error(), start.mean_error());
  const SavedWeightsVerdict v = JudgeAdaptedWeights(start, adapted, 0.05);
  EXPECT_LT(v.change, 0);
  EXPECT_LT(v.within_3_change, -0.05);
  EXPECT_FALSE(v.keep_adapted) << v.reason;
  EXPECT_NE(v.reason.find("too few"), std::string::npos) << v.reason;
  EXPECT_EQ(v.reason.find("too high"), std::string::npos) << v.reason;
}

TEST(SelfConsistencyTest, OnlyKeptNeighboursAreUsed) {
  const SyntheticSequence seq = test::RenderSmallScan({"object-turntable", 4, 64, 48});
  SceneRenderer renderer(seq.scene);
  SelfConsistencyConfig c;
  c.keep = 1;  // only the previous keyframe is kept: never two neighbours
  SelfConsistencyScore score(c);
  for (int i = 0; i < 4; ++i) {
    DepthView v;
    v.id = i;
    v.depth = renderer.Render(seq.camera, seq.T_world_cam[static_cast<size_t>(i)]).depth;
    v.camera = seq.camera;
    v.T_world_cam = seq.T_world_cam[static_cast<size_t>(i)];
    score.Add(i, v, {i - 1, i - 2, i - 3});
  }
  EXPECT_EQ(score.keyframes_scored(), 0);
  EXPECT_EQ(score.seen_pixels(), 0);
}

}  // namespace
}  // namespace adaptive_mvs
