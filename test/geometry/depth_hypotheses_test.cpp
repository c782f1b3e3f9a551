#include "adaptive_mvs/geometry/depth_hypotheses.h"

#include <gtest/gtest.h>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

TEST(DepthHypothesesTest, UniformDepthIsEvenlySpaced) {
  const auto d = SampleDepthHypotheses(1.0, 3.0, 5, DepthSampling::kUniformDepth);
  ASSERT_EQ(d.size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(d[i], 1.0 + 0.5 * i, 1e-12);
}

TEST(DepthHypothesesTest, InverseDepthIsEvenlySpacedInInverseDepth) {
  const auto d = SampleDepthHypotheses(0.3, 20.0, 64, DepthSampling::kUniformInverseDepth);
  ASSERT_EQ(d.size(), 64u);
  EXPECT_DOUBLE_EQ(d.front(), 0.3);
  EXPECT_DOUBLE_EQ(d.back(), 20.0);
  const double step = 1 / d[1] - 1 / d[0];
  for (int i = 1; i < 64; ++i) {
    EXPECT_GT(d[i], d[i - 1]);
    EXPECT_NEAR(1 / d[i] - 1 / d[i - 1], step, 1e-9);
  }
}

TEST(DepthHypothesesTest, MvsnetConvention) {
  const auto d = MvsnetDepthHypotheses(425.0, 2.5, 192);
  ASSERT_EQ(d.size(), 192u);
  EXPECT_DOUBLE_EQ(d[0], 425.0);
  EXPECT_DOUBLE_EQ(d[191], 425.0 + 191 * 2.5);
  EXPECT_THROW(MvsnetDepthHypotheses(425.0, 0.0, 192), InputError);
}

TEST(DepthHypothesesTest, RejectsInvalidRanges) {
  EXPECT_THROW(SampleDepthHypotheses(2.0, 1.0, 8, DepthSampling::kUniformDepth), InputError);
  EXPECT_THROW(SampleDepthHypotheses(0.0, 1.0, 8, DepthSampling::kUniformInverseDepth), InputError);
  EXPECT_THROW(SampleDepthHypotheses(1.0, 2.0, 1, DepthSampling::kUniformDepth), InputError);
  EXPECT_EQ(ParseDepthSampling("inverse_depth"), DepthSampling::kUniformInverseDepth);
  EXPECT_EQ(ParseDepthSampling("depth"), DepthSampling::kUniformDepth);
  EXPECT_THROW(ParseDepthSampling("log"), InputError);
}

}  // namespace
}  // namespace adaptive_mvs
