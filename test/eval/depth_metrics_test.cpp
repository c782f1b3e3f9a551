#include "adaptive_mvs/eval/depth_metrics.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/pfm.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

cv::Mat Mat22(float a, float b, float c, float d) {
  cv::Mat m(2, 2, CV_32FC1);
  m.at<float>(0, 0) = a;
  m.at<float>(0, 1) = b;
  m.at<float>(1, 0) = c;
  m.at<float>(1, 1) = d;
  return m;
}

TEST(DepthMetricsTest, HandComputedValues) {
  // Valid pairs (pred, gt): (1.1, 1), (2, 2), (3, 4); the fourth gt pixel is invalid.
  const cv::Mat gt = Mat22(1, 2, 4, 0);
  const cv::Mat pred = Mat22(1.1f, 2, 3, 5);
  DepthMetricsConfig config;
  config.abs_thresholds = {0.2, 2};
  const DepthMetrics m = ComputeDepthMetrics(pred, gt, cv::Mat(), config);
  const double e = 1.1f - 1.0;  // the float error of 1.1
  EXPECT_EQ(m.gt_pixels, 3);
  EXPECT_EQ(m.pixels, 3);
  EXPECT_DOUBLE_EQ(m.coverage, 1.0);
  EXPECT_NEAR(m.abs_rel, (e + 0 + 0.25) / 3, 1e-9);
  EXPECT_NEAR(m.sq_rel, (e * e + 0 + 0.25) / 3, 1e-9);
  EXPECT_NEAR(m.rmse, std::sqrt((e * e + 0 + 1) / 3), 1e-9);
  EXPECT_NEAR(m.mae, (e + 0 + 1) / 3, 1e-9);
  const double l1 = std::log(1.1f), l3 = std::log(0.75);
  EXPECT_NEAR(m.log_rmse, std::sqrt((l1 * l1 + l3 * l3) / 3), 1e-7);
  EXPECT_NEAR(m.delta_105, 1.0 / 3, 1e-12);  // only (2, 2)
  EXPECT_NEAR(m.delta_110, 1.0 / 3, 1e-12);  // 1.1f / 1 is just above 1.10
  EXPECT_NEAR(m.delta_125, 2.0 / 3, 1e-12);  // 4 / 3 is not below 1.25
  ASSERT_EQ(m.within.size(), 2u);
  EXPECT_NEAR(m.within[0], 2.0 / 3, 1e-12);
  EXPECT_NEAR(m.within[1], 1.0, 1e-12);
}

TEST(DepthMetricsTest, InvalidPredictionsLowerCoverageAndMasksAndRangesApply) {
  const cv::Mat gt = Mat22(1, 2, 3, 4);
  const cv::Mat pred = Mat22(1, NAN, 0, 4.4f);
  DepthMetricsAccumulator acc;
  acc.Add(pred, gt);
  DepthMetrics m = acc.Result();
  EXPECT_EQ(m.gt_pixels, 4);
  EXPECT_EQ(m.pixels, 2);
  EXPECT_DOUBLE_EQ(m.coverage, 0.5);
  EXPECT_NEAR(m.mae, (0 + 0.4) / 2, 1e-6);

  cv::Mat mask = cv::Mat::zeros(2, 2, CV_8UC1);
  mask.at<uint8_t>(0, 0) = 255;
  m = ComputeDepthMetrics(pred, gt, mask);
  EXPECT_EQ(m.gt_pixels, 1);
  EXPECT_DOUBLE_EQ(m.mae, 0);

  DepthMetricsConfig range;
  range.min_depth = 3.5;
  m = ComputeDepthMetrics(pred, gt, cv::Mat(), range);
  EXPECT_EQ(m.gt_pixels, 1);
  EXPECT_NEAR(m.abs_rel, 0.1, 1e-6);

  // Accumulation pools pixels: two images = one image of all their pixels.
  DepthMetricsAccumulator two;
  two.Add(pred, gt);
  two.Add(gt, gt);
  EXPECT_EQ(two.Result().pixels, 6);
  EXPECT_NEAR(two.Result().mae, 0.4 / 6, 1e-6);
}

TEST(DepthMetricsTest, MergedAccumulatorsEqualOnePooledAccumulator) {
  DepthMetricsConfig config;
  config.abs_thresholds = {0.5};
  const cv::Mat gt1 = Mat22(1, 2, 3, 4), pred1 = Mat22(1.2f, 2, NAN, 5);
  const cv::Mat gt2 = Mat22(2, 0, 1, 8), pred2 = Mat22(3, 1, 1.1f, 7);
  DepthMetricsAccumulator pooled(config), first(config), second(config);
  pooled.Add(pred1, gt1);
  pooled.Add(pred2, gt2);
  first.Add(pred1, gt1);
  second.Add(pred2, gt2);
  first.Merge(second);
  const DepthMetrics a = pooled.Result(), b = first.Result();
  EXPECT_EQ(b.gt_pixels, a.gt_pixels);
  EXPECT_EQ(b.pixels, a.pixels);
  EXPECT_DOUBLE_EQ(b.abs_rel, a.abs_rel);
  EXPECT_DOUBLE_EQ(b.rmse, a.rmse);
  EXPECT_DOUBLE_EQ(b.log_rmse, a.log_rmse);
  EXPECT_DOUBLE_EQ(b.delta_125, a.delta_125);
  ASSERT_EQ(b.within.size(), 1u);
  EXPECT_DOUBLE_EQ(b.within[0], a.within[0]);
  // Different threshold lists do not add up: a clear error.
  DepthMetricsAccumulator other;
  EXPECT_THROW(first.Merge(other), InputError);
}

TEST(DepthMetricsTest, MismatchedInputsAndBadFilesGiveClearErrors) {
  DepthMetricsAccumulator acc;
  try {
    acc.Add(cv::Mat(4, 4, CV_32FC1, cv::Scalar(1)), cv::Mat(8, 8, CV_32FC1, cv::Scalar(1)),
            cv::Mat(), "view 3");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("prediction is 4x4, ground truth 8x8"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(acc.Add(cv::Mat(4, 4, CV_8UC1), cv::Mat(4, 4, CV_32FC1)), InputError);
  DepthMetricsConfig bad;
  bad.abs_thresholds = {-1};
  EXPECT_THROW(DepthMetricsAccumulator{bad}, InputError);

  const fs::path dir = test::MakeScratchDir("amvs_depth");
  cv::Mat mm(3, 3, CV_16UC1, cv::Scalar(1500));
  mm.at<uint16_t>(1, 1) = 0;
  cv::imwrite((dir / "d.png").string(), mm);
  const cv::Mat d = ReadDepthFile((dir / "d.png").string());
  EXPECT_FLOAT_EQ(d.at<float>(0, 0), 1.5f);
  EXPECT_FLOAT_EQ(d.at<float>(1, 1), 0.f);
  cv::imwrite((dir / "rgb.png").string(), cv::Mat(3, 3, CV_8UC3, cv::Scalar(1, 2, 3)));
  EXPECT_THROW(ReadDepthFile((dir / "rgb.png").string()), InputError);
  std::ofstream(dir / "bad.pfm") << "P5\n3 3\n255\n";
  try {
    ReadDepthFile((dir / "bad.pfm").string());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.pfm"), std::string::npos);
  }
  EXPECT_THROW(ReadDepthFile((dir / "x.exr").string()), InputError);
  fs::remove_all(dir);
}

TEST(DepthMetricsTest, NearestResamplingPicksStridePixels) {
  cv::Mat full(8, 8, CV_32FC1);
  for (int r = 0; r < 8; ++r) {
    for (int c = 0; c < 8; ++c) full.at<float>(r, c) = static_cast<float>(10 * r + c);
  }
  const cv::Mat quarter = ResampleDepthNearest(full, cv::Size(2, 2));
  EXPECT_FLOAT_EQ(quarter.at<float>(0, 0), 0.f);
  EXPECT_FLOAT_EQ(quarter.at<float>(1, 1), 44.f);  // pixel (4, 4)
  EXPECT_FLOAT_EQ(quarter.at<float>(0, 1), 4.f);
}

}  // namespace
}  // namespace adaptive_mvs
