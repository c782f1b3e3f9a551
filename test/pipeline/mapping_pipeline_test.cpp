#include "adaptive_mvs/pipeline/mapping_pipeline.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <opencv2/core.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/fused_mvs_net.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "adaptive_mvs/pipeline/depth_range.h"
#include "adaptive_mvs/pipeline/depth_upsampling.h"
#include "adaptive_mvs/pipeline/save_rules.h"
#include "config_names.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

namespace fs = std::filesystem;

Frame PosedFrame(double x, double yaw_deg = 0, double stamp = 0) {
  Frame f;
  f.stamp_ns = StampFromSeconds(stamp);
  f.image = cv::Mat(32, 32, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5));
  f.camera = PinholeCamera(30, 30, 15.5, 15.5, 32, 32);
  f.T_world_cam = Eigen::Isometry3d::Identity();
  f.T_world_cam.translation() = Eigen::Vector3d(x, 0, 0);
  f.T_world_cam.linear() =
      Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return f;
}

TEST(KeyframeSelectorTest, TranslationRotationAndInterval) {
  KeyframeSelectorConfig c;
  c.min_translation = 0.05;
  c.min_rotation_deg = 5;
  KeyframeSelector s(c);
  int keyframes = 0;
  for (int i = 0; i <= 20; ++i) keyframes += s.Accept(PosedFrame(0.011 * i)) ? 1 : 0;
  EXPECT_EQ(keyframes, 5);  // every 5th: 0, 0.055, 0.11, 0.165, 0.22
  s.Reset();
  EXPECT_TRUE(s.Accept(PosedFrame(0, 0)));
  EXPECT_FALSE(s.Accept(PosedFrame(0, 4)));
  EXPECT_TRUE(s.Accept(PosedFrame(0, 6)));  // rotation alone
  c.min_interval = 1.0;
  KeyframeSelector t(c);
  EXPECT_TRUE(t.Accept(PosedFrame(0, 0, 0.0)));
  EXPECT_FALSE(t.Accept(PosedFrame(1, 0, 0.5)));  // moved, but too soon
  EXPECT_TRUE(t.Accept(PosedFrame(1, 0, 1.2)));
  // Time goes back (a looped bag): frames keep becoming keyframes as they move, the interval
  // counted from the new time.
  EXPECT_TRUE(t.Accept(PosedFrame(0, 0, 0.1)));
  EXPECT_FALSE(t.Accept(PosedFrame(1, 0, 0.6)));  // too soon after 0.1
  EXPECT_TRUE(t.Accept(PosedFrame(1, 0, 1.3)));
  KeyframeSelectorConfig no_interval;
  KeyframeSelector u(no_interval);
  EXPECT_TRUE(u.Accept(PosedFrame(0, 0, 50.0)));
  EXPECT_TRUE(u.Accept(PosedFrame(1, 0, 5.0)));
  EXPECT_FALSE(u.Accept(PosedFrame(1.01, 0, 5.1)));  // moved too little
  c.min_translation = -1;
  EXPECT_THROW(KeyframeSelector{c}, InputError);
}

TEST(SelectNeighboursTest, BaselineLimitsAndOrder) {
  WindowConfig c;
  c.min_baseline = 0.03;
  c.max_baseline = 0.5;
  const PinholeCamera cam(100, 100, 63.5, 47.5, 128, 96);
  PosedView ref{0, cam, Eigen::Isometry3d::Identity()};
  std::vector<PosedView> candidates;
  for (double x : {0.01, 0.1, 0.2, 0.8}) {  // too close, good, good, too far
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation().x() = x;
    candidates.push_back({static_cast<int64_t>(candidates.size() + 1), cam, T});
  }
  const auto chosen = SelectNeighbours(ref, candidates, 4, 2.0, c);
  ASSERT_EQ(chosen.size(), 2u);
  // At 2 m, 0.2 m of baseline is closer to the 5 degree prior than 0.1 m.
  EXPECT_EQ(chosen[0].first, 2);
  EXPECT_EQ(chosen[1].first, 1);
  EXPECT_GT(chosen[0].second, chosen[1].second);
}

TEST(FrameTest, RejectsBadFramesWithReasons) {
  Frame f = PosedFrame(0);
  EXPECT_NO_THROW(f.Check("f"));
  Frame wrong_type = f;
  wrong_type.image = cv::Mat(32, 32, CV_8UC3);
  EXPECT_THROW(wrong_type.Check("f"), InputError);
  Frame wrong_size = f;
  wrong_size.camera = PinholeCamera(30, 30, 15.5, 15.5, 64, 32);
  try {
    wrong_size.Check("f");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("64x32"), std::string::npos) << e.what();
  }
  Frame bad_pose = f;
  bad_pose.T_world_cam.matrix()(0, 0) = 2;
  EXPECT_THROW(bad_pose.Check("f"), InputError);
  Frame nan_pose = f;
  nan_pose.T_world_cam.translation().x() = NAN;
  EXPECT_THROW(nan_pose.Check("f"), InputError);
}

TEST(DepthUpsamplingTest, BilinearOnTheStrideGridAndGuidedEdges) {
  cv::Mat low(4, 4, CV_32FC1);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) low.at<float>(y, x) = 1.0f + x;
  const cv::Mat up = UpsampleBilinear(low, 4);
  ASSERT_EQ(up.cols, 16);
  EXPECT_FLOAT_EQ(up.at<float>(0, 4), 2.0f);  // pixel 4 k is low pixel k
  EXPECT_FLOAT_EQ(up.at<float>(0, 6), 2.5f);
  // An invalid low pixel is left out, not averaged in as 0.
  low.at<float>(0, 2) = 0;
  EXPECT_FLOAT_EQ(UpsampleBilinear(low, 4).at<float>(0, 6), 2.0f);

  // A depth step aligned with a colour edge stays a step with the guide, a ramp without.
  cv::Mat step(8, 8, CV_32FC1), guide(32, 32, CV_32FC3);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) step.at<float>(y, x) = x < 4 ? 1.0f : 3.0f;
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x)
      guide.at<cv::Vec3f>(y, x) =
          x < 14 ? cv::Vec3f(0.1f, 0.1f, 0.1f) : cv::Vec3f(0.9f, 0.9f, 0.9f);
  const cv::Mat guided = UpsampleGuided(step, guide, 4);
  const cv::Mat plain = UpsampleBilinear(step, 4);
  // Output pixel 13 (input pixel 13, dark side) lies between low pixels 3 and 4.
  EXPECT_NEAR(guided.at<float>(4, 13), 1.0f, 0.05f);
  EXPECT_NEAR(plain.at<float>(4, 13), 1.5f, 1e-5f);
  // Output pixel 15 (bright side) between the same two: 2.5 when blurred, 3 when guided.
  EXPECT_NEAR(guided.at<float>(4, 15), 3.0f, 0.05f);
  EXPECT_NEAR(plain.at<float>(4, 15), 2.5f, 1e-5f);
  EXPECT_THROW(UpsampleBilinear(step, 3), InputError);
}

TEST(DepthUpsamplingTest, TheRefinedDepthsStrideTwoGrid) {
  // The published grid: as configured (4 / factor), never coarser than the network's.
  EXPECT_EQ(OutputStride(1, 4), 4);
  EXPECT_EQ(OutputStride(2, 4), 2);
  EXPECT_EQ(OutputStride(4, 4), 1);
  EXPECT_EQ(OutputStride(1, 2), 2);
  EXPECT_EQ(OutputStride(2, 2), 2);
  EXPECT_EQ(OutputStride(4, 2), 1);
  EXPECT_THROW(OutputStride(3, 4), InputError);
  EXPECT_THROW(OutputStride(1, 8), InputError);
  // Guided upsampling of a stride-2 map to the input size: the guide is 2x the map.
  cv::Mat step(8, 8, CV_32FC1), guide(16, 16, CV_32FC3);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) step.at<float>(y, x) = x < 4 ? 1.0f : 3.0f;
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 16; ++x)
      guide.at<cv::Vec3f>(y, x) = x < 7 ? cv::Vec3f(0.1f, 0.1f, 0.1f) : cv::Vec3f(0.9f, 0.9f, 0.9f);
  const cv::Mat guided = UpsampleGuided(step, guide, 2);
  ASSERT_EQ(guided.cols, 16);
  // Output pixel 7 (bright, between map pixels 3 and 4): 2 when blurred, 3 when guided.
  EXPECT_NEAR(UpsampleBilinear(step, 2).at<float>(4, 7), 2.0f, 1e-5f);
  EXPECT_NEAR(guided.at<float>(4, 7), 3.0f, 0.05f);
  EXPECT_NEAR(guided.at<float>(4, 5), 1.0f, 0.05f);
  EXPECT_THROW(UpsampleGuided(step, guide, 4), InputError);  // 4 does not divide stride 2
  EXPECT_THROW(UpsampleGuided(step, cv::Mat(24, 24, CV_32FC3), 2), InputError);
}

TEST(DepthRangeTest, QuantilesWidenedByTheMarginWithinTheOuterRange) {
  DepthRangeConfig c;  // 2 % / 98 %, ratio >= 2
  EXPECT_DOUBLE_EQ(c.margin, 1.0);
  c.margin = 0.25;
  std::vector<float> room;
  for (int i = 0; i <= 1000; ++i) room.push_back(1.0f + 2.0f * i / 1000);  // 1..3 m
  room.push_back(0.01f);  // outliers beyond the quantiles
  room.push_back(300.0f);
  room.push_back(NAN);
  room.push_back(0.0f);
  DepthRangeFit f = FitDepthRange(room, c, 0.3, 20);
  ASSERT_TRUE(f.fitted) << f.reason;
  EXPECT_NEAR(f.depth_min, 1.04 / 1.25, 0.01);
  EXPECT_NEAR(f.depth_max, 2.96 * 1.25, 0.02);
  EXPECT_NEAR(f.median, 2.0, 0.01);
  // A wall at 2 m: widened to the minimum ratio about 2 m.
  f = FitDepthRange(std::vector<float>(500, 2.0f), c, 0.3, 20);
  ASSERT_TRUE(f.fitted);
  EXPECT_NEAR(f.depth_max / f.depth_min, 2.0, 1e-9);
  EXPECT_NEAR(std::sqrt(f.depth_min * f.depth_max), 2.0, 1e-9);
  // Near the outer limit the range slides inside it and keeps its ratio.
  f = FitDepthRange(std::vector<float>(500, 0.32f), c, 0.3, 20);
  EXPECT_DOUBLE_EQ(f.depth_min, 0.3);
  EXPECT_NEAR(f.depth_max, 0.6, 1e-9);
  // An open end takes the outer one; too few depths keep the outer range.
  f = FitDepthRange(room, c, 0.3, 20, false, true);
  EXPECT_DOUBLE_EQ(f.depth_max, 20);
  EXPECT_NEAR(f.depth_min, 1.04 / 1.25, 0.01);
  f = FitDepthRange(std::vector<float>(10, 2.0f), c, 0.3, 20);
  EXPECT_FALSE(f.fitted);
  EXPECT_DOUBLE_EQ(f.depth_min, 0.3);
  EXPECT_DOUBLE_EQ(f.depth_max, 20);
  c.margin = -1;
  EXPECT_THROW(c.Validate(), InputError);
}

TEST(DepthRangeTest, FittedRangeKeepsTheCheckpointsPlaneSpacingOrTakesAllPlanes) {
  const std::vector<double> outer =
      SampleDepthHypotheses(0.3, 20, 64, DepthSampling::kUniformInverseDepth);
  const double step = 1 / outer[0] - 1 / outer[1];
  DepthRangeConfig c;  // spacing, >= 16 planes
  // 1..3 m spans (1 - 1/3) / step = 12.8 steps: 16 planes, widened to 15 steps.
  std::vector<double> h = FittedHypotheses(1.0, 3.0, outer, DepthSampling::kUniformInverseDepth, c);
  ASSERT_EQ(h.size(), 16u);
  for (size_t i = 1; i < h.size(); ++i) EXPECT_NEAR(1 / h[i - 1] - 1 / h[i], step, 1e-9);
  EXPECT_LT(h.front(), 1.0);
  EXPECT_GT(h.back(), 3.0);
  EXPECT_NEAR(h.front() * h.back(), 1.0 * 3.0, 1e-9);  // one factor on both ends
  // A wider range takes more planes (a multiple of 8); the outer range all 64.
  EXPECT_EQ(FittedHypotheses(0.5, 4.0, outer, DepthSampling::kUniformInverseDepth, c).size(), 40u);
  h = FittedHypotheses(0.3, 20, outer, DepthSampling::kUniformInverseDepth, c);
  ASSERT_EQ(h.size(), 64u);
  EXPECT_NEAR(h.front(), 0.3, 1e-9);
  EXPECT_NEAR(h.back(), 20, 1e-6);
  // At an end of the outer range the widening goes inwards.
  h = FittedHypotheses(0.3, 0.35, outer, DepthSampling::kUniformInverseDepth, c);
  EXPECT_NEAR(h.front(), 0.3, 1e-9);
  EXPECT_NEAR(1 / h.front() - 1 / h.back(), 15 * step, 1e-9);
  // "all": the checkpoint's D over exactly the fitted range.
  c.planes = "all";
  h = FittedHypotheses(1.0, 3.0, outer, DepthSampling::kUniformInverseDepth, c);
  ASSERT_EQ(h.size(), 64u);
  EXPECT_DOUBLE_EQ(h.front(), 1.0);
  EXPECT_NEAR(h.back(), 3.0, 1e-9);
  c.planes = "some";
  EXPECT_THROW(c.Validate(), InputError);
  // auto (the default): all planes for weights trained on each sample's own range.
  EXPECT_EQ(DepthRangeConfig().planes, "auto");
  EXPECT_EQ(ResolvePlanes("auto", true), "all");
  EXPECT_EQ(ResolvePlanes("auto", false), "spacing");
  EXPECT_EQ(ResolvePlanes("spacing", true), "spacing");
  EXPECT_EQ(ResolvePlanes("all", false), "all");
}

TEST(DepthRangeTest, HistoryIsWarpedIntoTheReferenceAndMustCoverIt) {
  const PinholeCamera grid(20, 20, 15.5, 11.5, 32, 24);
  DepthView wall;  // a fronto-parallel wall 2 m in front of the history camera
  wall.depth = cv::Mat(24, 32, CV_32FC1, cv::Scalar(2.0f));
  wall.confidence = cv::Mat(24, 32, CV_32FC1, cv::Scalar(0.9f));
  wall.camera = grid;
  const std::vector<RangeHistoryView> history = {{&wall, 0.35, 5.0}};
  DepthRangeConfig c;
  c.min_ratio = 1.01;
  const double k = 1 + c.margin;
  // The reference 0.5 m behind the history camera sees the wall at 2.5 m.
  Eigen::Isometry3d T_ref = Eigen::Isometry3d::Identity();
  T_ref.translation().z() = -0.5;
  DepthRangeFit f = FitDepthRangeFromHistory(grid, T_ref, history, c, 0.3, 20);
  ASSERT_TRUE(f.fitted) << f.reason;
  EXPECT_NEAR(f.median, 2.5, 1e-4);
  EXPECT_NEAR(f.depth_min, 2.5 / k, 1e-3);
  EXPECT_NEAR(f.depth_max, 2.5 * k, 1e-3);
  EXPECT_GT(f.coverage, 0.5);
  // Unconfident pixels are not read.
  c.min_confidence = 0.95;
  f = FitDepthRangeFromHistory(grid, T_ref, history, c, 0.3, 20);
  EXPECT_FALSE(f.fitted);
  c.min_confidence = 0.3;
  // Turned away from the wall: nothing covers the view, the outer range, and why.
  Eigen::Isometry3d T_away = Eigen::Isometry3d::Identity();
  T_away.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  f = FitDepthRangeFromHistory(grid, T_away, history, c, 0.3, 20);
  EXPECT_FALSE(f.fitted);
  EXPECT_DOUBLE_EQ(f.depth_min, 0.3);
  EXPECT_DOUBLE_EQ(f.depth_max, 20);
  EXPECT_NE(f.reason.find("covers"), std::string::npos) << f.reason;
  EXPECT_FALSE(FitDepthRangeFromHistory(grid, T_ref, {}, c, 0.3, 20).fitted);
  // History at the far end of its own planes: the scene goes on, the far end opens.
  const std::vector<RangeHistoryView> saturated = {{&wall, 0.35, 1.9}};
  f = FitDepthRangeFromHistory(grid, T_ref, saturated, c, 0.3, 20);
  ASSERT_TRUE(f.fitted);
  EXPECT_DOUBLE_EQ(f.depth_max, 20);
  EXPECT_NEAR(f.depth_min, 2.5 / k, 1e-3);
}

TEST(DepthRangeTest, ParallaxOfAWindow) {
  const PinholeCamera cam(100, 100, 63.5, 47.5, 128, 96);
  const PosedCamera ref{cam, Eigen::Isometry3d::Identity()};
  PosedCamera turned = ref;  // pure rotation: no parallax at any depth
  turned.T_world_cam.linear() = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY()).toRotationMatrix();
  WindowParallax w = MeasureWindowParallax(ref, {turned}, 2.0);
  EXPECT_NEAR(w.median_deg, 0.0, 1e-6);
  EXPECT_GT(w.seen_fraction, 0.8);
  // 0.1 m sideways at 2 m: about atan(0.05) (less towards the edges, which are further away).
  PosedCamera side = ref;
  side.T_world_cam.translation().x() = 0.1;
  w = MeasureWindowParallax(ref, {turned, side}, 2.0);
  const double centre = std::atan(0.1 / 2.0) * 180 / M_PI;
  EXPECT_LT(w.median_deg, centre);
  EXPECT_GT(w.median_deg, 0.8 * centre);
  EXPECT_LT(MeasureWindowParallax(ref, {side}, 4.0).median_deg, 0.6 * w.median_deg);  // farther
  // A source with a baseline that sees less than half of the view: most pixels get nothing.
  PosedCamera away = side;
  away.T_world_cam.linear() = Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitY()).toRotationMatrix();
  w = MeasureWindowParallax(ref, {away}, 2.0);
  EXPECT_LT(w.seen_fraction, 0.5);
  EXPECT_EQ(w.median_deg, 0.0);
  EXPECT_EQ(MeasureWindowParallax(ref, {}, 2.0).median_deg, 0.0);
}

// Validate's errors name the key the user wrote, for the parts nested in the pipeline's config
// too (the map's consistency thresholds once named a flag of amvs fuse).
TEST(MappingPipelineConfigTest, EveryValidateErrorNamesAFieldOfTheTable) {
  MappingPipelineConfig c;
  c.model_path = "x.pt";
  EXPECT_GT(test::ExpectValidateNamesTableFields(MappingPipelineConfigFields(), c), 60);
  auto message = [](const MappingPipelineConfig& bad) -> std::string {
    try {
      bad.Validate();
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  MappingPipelineConfig b = c;
  b.map.consistency.max_reprojection_px = -1;
  EXPECT_EQ(message(b).rfind("map_max_reprojection_px: must be > 0 pixels", 0), 0) << message(b);
  b = c;
  b.adaptation.loss.gamma_ssim = -1;
  EXPECT_EQ(message(b).rfind("adaptation_gamma_ssim: ", 0), 0) << message(b);
  b = c;
  b.adaptation.max_input_height = 8;
  EXPECT_EQ(message(b).rfind("adaptation_max_input_height: ", 0), 0) << message(b);
  b = c;
  b.depth_range.percentile_low = 0.9;
  b.depth_range.percentile_high = 0.1;
  EXPECT_EQ(message(b).rfind("depth_range_percentile_low/depth_range_percentile_high: ", 0), 0)
      << message(b);
}

TEST(ConfigFieldNamerTest, NamesNestedMembersAndTheFirstNameGivenWins) {
  MappingPipelineConfig c;
  const ConfigFieldNamer name(MappingPipelineConfigFields(), c);
  EXPECT_EQ(name(c.adaptation.loss.gamma_mask), "adaptation_gamma_mask");
  EXPECT_EQ(name(c.map.consistency.min_confidence), "map_min_confidence");
  EXPECT_EQ(name(c.model_path), "model_path");
  // A caller's names override a struct's own, which fill in the rest.
  ConsistencyConfig consistency;
  ConfigFieldNamer flags;
  flags.AddName(consistency.max_relative_depth, "--rel-depth");
  flags.Add(ConsistencyConfigFields(), consistency);
  EXPECT_EQ(flags(consistency.max_relative_depth), "--rel-depth");
  EXPECT_EQ(flags(consistency.num_threads), "num_threads");
  // A member no table names is a defect of the tables, not an input error.
  EXPECT_THROW(name(c.map.eviction_target), std::logic_error);
  EXPECT_THROW(name(consistency.num_threads), std::logic_error);  // another object
}

TEST(MappingPipelineConfigTest, ValidationAndYaml) {
  MappingPipelineConfig c;
  c.model_path = "x.pt";
  EXPECT_NO_THROW(c.Validate());
  auto expect_error = [](MappingPipelineConfig bad, const std::string& field) {
    try {
      bad.Validate();
      FAIL() << "no error for " << field;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  MappingPipelineConfig b = c;
  b.num_depths = 20;
  expect_error(b, "num_depths");
  b = c;
  b.queue_policy = "lossless";
  expect_error(b, "queue_policy");
  b = c;
  b.adaptation.lr = -1;
  expect_error(b, "adaptation_lr");
  b = c;
  b.adaptation.loss.view_reduction = "max";
  expect_error(b, "adaptation_view_reduction");
  b = c;
  b.adaptation.step_windows = 0;
  expect_error(b, "adaptation_step_windows");
  b = c;
  b.adaptation.min_parallax_deg = 90;
  expect_error(b, "adaptation_min_parallax_deg");
  b = c;
  b.output.upsample_factor = 3;
  expect_error(b, "depth_upsample_factor");
  b = c;
  b.model_path.clear();
  expect_error(b, "model_path");
  b = c;
  b.num_depths = 100000;  // a multiple of 8 no memory holds
  expect_error(b, "num_depths");
  b = c;
  b.depth_range.mode = "auto";
  expect_error(b, "depth_range");
  b = c;
  b.depth_range.mode = "fixed";  // without depth_min / depth_max
  expect_error(b, "depth_range");
  b.depth_min = 0.5;
  b.depth_max = 4;
  EXPECT_NO_THROW(b.Validate());
  b.depth_range.mode = "checkpoint";  // contradicts the explicit range
  expect_error(b, "depth_range");
  b = c;
  b.windows.min_parallax_deg = -1;
  expect_error(b, "min_parallax_deg");

  const fs::path dir = test::MakeScratchDir("amvs_pcfg");
  const std::string good = (dir / "good.yaml").string();
  std::ofstream(good) << "adaptation_lr: 2.5e-5\nmax_input_width: 160\nworld_frame: map\n"
                         "depth_upsample: guided\n";
  MappingPipelineConfig y;
  LoadMappingPipelineConfigYaml(good, &y, {"world_frame"});
  EXPECT_DOUBLE_EQ(y.adaptation.lr, 2.5e-5);
  EXPECT_EQ(y.max_input_width, 160);
  EXPECT_EQ(y.output.upsample, "guided");
  try {
    LoadMappingPipelineConfigYaml(good, &y);  // world_frame is not the pipeline's
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("world_frame"), std::string::npos);
  }
  const std::string bad = (dir / "bad.yaml").string();
  std::ofstream(bad) << "inference_neighbours: many\n";
  try {
    LoadMappingPipelineConfigYaml(bad, &y);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("inference_neighbours"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("many"), std::string::npos) << e.what();
  }
  // Every field reads back what it wrote.
  for (const auto& f : MappingPipelineConfigFields()) {
    MappingPipelineConfig d;
    EXPECT_NO_THROW(f.set(d, f.get(d))) << f.name;
  }
  fs::remove_all(dir);
}

TEST(MappingPipelineTest, MissingAndCorruptModelsAreNamed) {
  MappingPipelineConfig c;
  c.model_path = "/nonexistent/weights.pt";
  try {
    MappingPipeline p(c);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/weights.pt"), std::string::npos);
  }
  const fs::path corrupt = fs::path(test::MakeScratchDir("amvs_corrupt")) / "corrupt.pt";
  std::ofstream(corrupt) << "not a checkpoint";
  c.model_path = corrupt.string();
  try {
    MappingPipeline p(c);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(corrupt.string()), std::string::npos) << e.what();
  }
  fs::remove_all(corrupt.parent_path());
}

// Adds |d - g| / g over the pixels of `o` with both depth and ground truth, and their count.
void AddAbsRel(const KeyframeOutput& o, double* abs_rel, int64_t* n) {
  for (int y = 0; y < o.depth.rows; ++y) {
    for (int x = 0; x < o.depth.cols; ++x) {
      const float g = o.depth_gt.at<float>(y, x), d = o.depth.at<float>(y, x);
      if (g > 0 && d > 0) {
        *abs_rel += std::fabs(d - g) / g;
        ++*n;
      }
    }
  }
}

class PipelineRunTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    frames_ = new std::vector<Frame>(test::RenderFrames("indoor-room", 14, 160, 128));
  }
  static void TearDownTestSuite() { delete frames_; }

  static MappingPipelineConfig Config() {
    MappingPipelineConfig c;
    c.model_path = test::DefaultModelFile();
    c.device = "cpu";
    c.inference_threads = 2;
    c.adaptation.threads = 1;
    c.adaptation.min_parallax_deg = 0;  // the tests below set what they test
    c.adaptation.min_improvement = 0;
    c.adaptation.steps_per_keyframe = 1;
    c.adaptation.step_windows = 1;
    c.adaptation.loss_views = 0;
    c.max_input_width = 160;
    c.max_input_height = 128;
    c.queue_policy = "block";
    c.keyframes.min_translation = 0.03;
    c.keyframes.min_rotation_deg = 3;
    c.inference_queue_size = 2;
    return c;
  }

  // Self-training on the rendered room, audited against its exact depth, without the guard:
  // small windows with two loss views, targets learnt at weight 1 beside L_self.
  static MappingPipelineConfig SelfTrainingConfig() {
    MappingPipelineConfig c = Config();
    c.adaptation.loss_views = 2;
    c.adaptation.max_input_width = 96;
    c.adaptation.max_input_height = 96;
    c.adaptation.audit = true;
    c.adaptation.guard = false;
    c.adaptation.selftrain_weight = 1;
    c.adaptation.selftrain_min_confidence = 0.3;
    c.adaptation.selftrain_max_relative_depth = 0.02;
    return c;
  }
  static std::vector<Frame>* frames_;
};
std::vector<Frame>* PipelineRunTest::frames_ = nullptr;

TEST_F(PipelineRunTest, InfersPublishesAndGrowsTheMap) {
  MappingPipelineConfig c = Config();
  c.adaptation.enabled = false;
  c.output.upsample_factor = 2;
  MappingPipeline p(c);
  std::mutex m;
  std::vector<KeyframeOutput> outputs;
  p.SetOutputCallback([&](const KeyframeOutput& o) {
    std::lock_guard<std::mutex> lock(m);
    outputs.push_back(o);
  });
  p.Start();
  int keyframes = 0;
  for (const Frame& f : *frames_) keyframes += p.AddFrame(f) ? 1 : 0;
  p.Flush();
  const PipelineStats s = p.stats();
  p.Stop();
  EXPECT_EQ(s.frames_received, static_cast<int64_t>(frames_->size()));
  EXPECT_EQ(s.keyframes, keyframes);
  ASSERT_GE(keyframes, 6);
  // The first keyframe has no neighbour; with "block" nothing is dropped.
  EXPECT_EQ(s.keyframes_dropped, 0);
  EXPECT_EQ(s.inferences + s.keyframes_withheld + s.keyframes_without_neighbours, keyframes);
  ASSERT_EQ(static_cast<int64_t>(outputs.size()), s.inferences + s.keyframes_withheld);
  ASSERT_GE(s.inferences, 5);
  double abs_rel = 0;
  int64_t n = 0;
  for (const auto& o : outputs) {
    EXPECT_EQ(o.depth.cols, 80);        // 160 / 4 * 2
    if (!o.withheld.empty()) continue;  // no depth, no cloud (DepthRange tests below)
    EXPECT_EQ(o.depth.rows, 64);
    EXPECT_EQ(o.depth.type(), CV_32FC1);
    EXPECT_EQ(o.confidence.size(), o.depth.size());
    EXPECT_EQ(o.camera.width(), 80);
    EXPECT_EQ(o.frame_id, "camera_optical");
    EXPECT_FALSE(o.cloud.empty());
    EXPECT_FALSE(o.neighbour_ids.empty());
    bool stamp_found = false;
    for (const Frame& f : *frames_) stamp_found |= f.stamp_ns == o.stamp_ns;
    EXPECT_TRUE(stamp_found);
    ASSERT_EQ(o.depth_gt.size(), o.depth.size());
    AddAbsRel(o, &abs_rel, &n);
    // Cloud points are in the camera frame: in front of it.
    for (const auto& pt : o.cloud.points) ASSERT_GT(pt.z(), 0.f);
  }
  ASSERT_GT(n, 1000);
  abs_rel /= static_cast<double>(n);
  std::cout << "pipeline AbsRel over " << outputs.size() << " keyframes: " << abs_rel << "\n";
  EXPECT_LT(abs_rel, 0.3);
  EXPECT_GT(s.map.voxels, 100u);
  // The save rules of the node's services and shutdown: the folder is made; an empty map and
  // weights that were never adapted leave the files saved earlier alone.
  const fs::path dir = test::MakeScratchDir("amvs_saves");
  const fs::path ply = dir / "maps" / "map.ply";
  const SaveResult saved = SaveMapUnlessEmpty(p, ply.string());
  EXPECT_TRUE(saved.saved);
  EXPECT_NE(saved.message.find("voxels) to " + ply.string()), std::string::npos) << saved.message;
  const uintmax_t size = fs::file_size(ply);
  EXPECT_GT(size, 1000u);
  p.ClearMap();
  EXPECT_EQ(p.stats().map.voxels, 0u);
  const SaveResult empty = SaveMapUnlessEmpty(p, ply.string());
  EXPECT_FALSE(empty.saved);
  EXPECT_NE(empty.message.find("left as it was"), std::string::npos) << empty.message;
  EXPECT_EQ(fs::file_size(ply), size);
  ASSERT_EQ(p.stats().adaptation.weights_version, 0);
  const fs::path weights = dir / "weights.pt";
  { std::ofstream(weights) << "earlier"; }
  EXPECT_FALSE(SaveServingWeights(p, weights.string(), /*only_if_adapted=*/true).saved);
  EXPECT_EQ(fs::file_size(weights), 7u);
  EXPECT_TRUE(SaveServingWeights(p, weights.string(), /*only_if_adapted=*/false).saved);
  EXPECT_GT(fs::file_size(weights), 1000u);
  fs::remove_all(dir);
}

TEST_F(PipelineRunTest, ARefinedModelPublishesAndFusesItsHalfResolutionDepth) {
  // The default weights with a fresh refinement: the refined depth is the upsampled coarse one,
  // on the stride-2 grid, which upsample_factor 1 ("the network's grid") then publishes.
  CheckpointInfo info;
  AdaptiveMvsNet plain = LoadCheckpoint(test::DefaultModelFile(), torch::kCPU, &info);
  info.config.refine = true;
  AdaptiveMvsNet refined(info.config);
  LoadNamedTensors(NamedTensors(*plain), *refined, "default weights", {"refine."});
  const fs::path weights = fs::path(test::MakeScratchDir("amvs_refined")) / "refined.pt";
  SaveCheckpoint(weights.string(), *refined, info);
  MappingPipelineConfig c = Config();
  c.model_path = weights.string();
  c.adaptation.enabled = false;
  c.output.upsample_factor = 1;
  MappingPipeline p(c);
  std::mutex m;
  std::vector<KeyframeOutput> outputs;
  p.SetOutputCallback([&](const KeyframeOutput& o) {
    std::lock_guard<std::mutex> lock(m);
    outputs.push_back(o);
  });
  p.Start();
  for (const Frame& f : *frames_) p.AddFrame(f);
  p.Flush();
  const PipelineStats s = p.stats();
  p.Stop();
  fs::remove_all(weights.parent_path());
  ASSERT_GE(outputs.size(), 3u);
  double abs_rel = 0;
  int64_t n = 0;
  size_t integrated = 0;
  for (const auto& o : outputs) {
    EXPECT_EQ(o.depth.cols, 80);  // 160 / 2
    EXPECT_EQ(o.depth.rows, 64);
    EXPECT_EQ(o.camera.width(), 80);
    EXPECT_EQ(o.camera.width() * 2, o.image.cols);  // ScaledForStride(2) of the input camera
    ASSERT_EQ(o.confidence.size(), o.depth.size());
    ASSERT_EQ(o.depth_gt.size(), o.depth.size());
    AddAbsRel(o, &abs_rel, &n);
    for (const auto& pt : o.cloud.points) ASSERT_GT(pt.z(), 0.f);
    // The map integrates the keyframe on the same grid (once it has neighbours).
    EXPECT_TRUE(o.map_update.valid_pixels == 0 || o.map_update.valid_pixels == 80 * 64)
        << o.map_update.valid_pixels;
    integrated += o.map_update.valid_pixels > 0;
  }
  ASSERT_GT(n, 1000);
  abs_rel /= static_cast<double>(n);
  std::cout << "pipeline with a fresh refinement, AbsRel over " << outputs.size()
            << " keyframes: " << abs_rel << "\n";
  EXPECT_LT(abs_rel, 0.3);
  // Every inferred keyframe but the first (no neighbour depth yet) went into the map.
  EXPECT_GE(static_cast<int64_t>(integrated) + 1, s.inferences);
}

TEST_F(PipelineRunTest, BurstIsBoundedAndCountedWhenDropping) {
  MappingPipelineConfig c = Config();
  c.adaptation.enabled = false;
  c.queue_policy = "drop_oldest";
  c.inference_queue_size = 1;
  c.keyframes.min_translation = 0;  // every frame is a keyframe
  c.keyframes.min_rotation_deg = 0;
  MappingPipeline p(c);
  p.Start();
  int max_queued = 0;
  for (int round = 0; round < 2; ++round) {
    for (const Frame& f : *frames_) {
      Frame g = f;
      g.stamp_ns += StampFromSeconds(round * 10.0);
      p.AddFrame(g);  // never waits for the network
      max_queued = std::max(max_queued, p.stats().queued);
    }
  }
  p.Flush();
  const PipelineStats s = p.stats();
  p.Stop();
  EXPECT_LE(max_queued, 1);
  EXPECT_EQ(s.keyframes, 2 * static_cast<int64_t>(frames_->size()));
  EXPECT_GT(s.keyframes_dropped, 0);
  EXPECT_EQ(
      s.inferences + s.keyframes_withheld + s.keyframes_dropped + s.keyframes_without_neighbours,
      s.keyframes);
}

TEST_F(PipelineRunTest, AdaptationChangesTheServedWeightsAndSavesThem) {
  MappingPipelineConfig c = Config();
  c.adaptation.guard = false;  // accept every check: the swap path is what is tested here
  c.adaptation.validate_every = 2;
  c.adaptation.steps_per_keyframe = 2;
  c.adaptation.lr = 1e-4;
  // Adaptation windows at their own, smaller size; inference keeps its own.
  c.adaptation.max_input_width = 96;
  c.adaptation.max_input_height = 96;
  MappingPipeline p(c);
  std::mutex m;
  std::vector<int64_t> versions;
  std::atomic<int> published{0};
  p.SetOutputCallback([&](const KeyframeOutput& o) {
    std::lock_guard<std::mutex> lock(m);
    versions.push_back(o.weights_version);
  });
  p.SetWeightsCallback([&](std::shared_ptr<const WeightSet>) { ++published; });
  p.Start();
  for (size_t i = 0; i < 8; ++i) p.AddFrame(frames_->at(i));
  p.Flush();
  const PipelineStats s = p.stats();
  EXPECT_GE(s.adaptation.steps, 6);
  EXPECT_GT(s.adaptation.accepted_updates, 0);
  EXPECT_EQ(s.adaptation.weights_version, published.load());
  EXPECT_TRUE(std::is_sorted(versions.begin(), versions.end()));
  EXPECT_GT(versions.back(), 0) << "later keyframes are inferred with adapted weights";
  EXPECT_GT(s.adaptation.window_width, 0);
  EXPECT_LE(s.adaptation.window_width, 96);
  EXPECT_LE(s.adaptation.window_height, 96);
  EXPECT_EQ(s.adaptation.window_width % 32, 0);
  EXPECT_EQ(s.adaptation.window_height % 32, 0);
  EXPECT_LT(s.adaptation.window_width, p.input_width()) << "inference keeps its own size";
  const fs::path out = fs::path(test::MakeScratchDir("amvs_adapted")) / "adapted.pt";
  p.SaveWeights(out.string());
  EXPECT_TRUE(fs::exists(out));
  p.SetAdaptationEnabled(false);
  EXPECT_EQ(p.stats().adaptation.state, "paused");
  p.ResetAdaptation();
  EXPECT_EQ(p.stats().adaptation.steps, 0);
  p.Stop();
  fs::remove_all(out.parent_path());
}

// Adaptation windows without parallax are not added: counted, no step is taken on them; with
// ground truth on the frames the guard's decisions are audited against it.
// Runs the first `n` frames through a pipeline with `c`, then a guard check; its stats and the
// guard's decisions.
PipelineStats RunAndCheckTheGuard(const MappingPipelineConfig& c, const std::vector<Frame>& frames,
                                  size_t n, std::vector<GuardDecision>* decisions) {
  MappingPipeline p(c);
  p.Start();
  for (size_t i = 0; i < n; ++i) p.AddFrame(frames.at(i));
  p.Flush();
  p.CheckAdaptationNow();
  const PipelineStats s = p.stats();
  *decisions = p.guard_decisions();
  p.Stop();
  return s;
}

TEST_F(PipelineRunTest, WindowsWithoutParallaxAreNotAdaptedOnAndGuardDecisionsAreAudited) {
  MappingPipelineConfig c = Config();
  c.adaptation.max_input_width = 96;
  c.adaptation.max_input_height = 96;
  c.adaptation.steps_per_keyframe = 2;
  c.adaptation.min_parallax_deg = 60;  // no window of a room walk-through triangulates this wide
  {
    MappingPipeline p(c);
    p.Start();
    for (size_t i = 0; i < 8; ++i) p.AddFrame(frames_->at(i));
    p.Flush();
    const PipelineStats s = p.stats();
    p.Stop();
    EXPECT_GT(s.inferences, 2);
    EXPECT_GE(s.adaptation.skipped_windows, s.inferences - s.keyframes_without_neighbours - 1);
    EXPECT_GT(s.adaptation.skipped_windows, 0);
    EXPECT_EQ(s.adaptation.steps, 0) << "no window was added, no step granted";
    EXPECT_EQ(s.adaptation.replay_size + s.adaptation.holdout_windows, 0);
    EXPECT_NE(s.adaptation.last_event.find("adaptation_min_parallax_deg"), std::string::npos)
        << s.adaptation.last_event;
  }
  c.adaptation.min_parallax_deg = 0.5;
  c.adaptation.audit = true;
  c.adaptation.holdout_every = 2;
  c.adaptation.validate_every = 2;
  ASSERT_FALSE(frames_->at(0).depth_gt.empty()) << "the rendered frames carry their depth";
  std::vector<GuardDecision> d;
  const PipelineStats s = RunAndCheckTheGuard(c, *frames_, 10, &d);
  EXPECT_EQ(s.adaptation.skipped_windows, 0);
  EXPECT_GT(s.adaptation.steps, 0);
  ASSERT_FALSE(d.empty());
  EXPECT_EQ(static_cast<int64_t>(d.size()), s.adaptation.audited_decisions);
  EXPECT_EQ(static_cast<int64_t>(d.size()),
            s.adaptation.accepted_updates + s.adaptation.rejected_updates + s.adaptation.reverts);
  int64_t accepted_worse = 0, rejected_better = 0, reverts = 0, inconsistent = 0;
  bool serving_is_initial = true;
  for (const GuardDecision& g : d) {
    EXPECT_GT(g.windows, 0);
    EXPECT_TRUE(g.abs_rel_serving > 0 && g.abs_rel_serving < 1) << g.abs_rel_serving;
    EXPECT_TRUE(g.abs_rel_candidate > 0 && g.abs_rel_candidate < 1) << g.abs_rel_candidate;
    // The initial weights are scored exactly while the serving weights are not them.
    EXPECT_EQ(std::isfinite(g.photometric_initial), !serving_is_initial) << "step " << g.step;
    EXPECT_FALSE(g.accepted && g.reverted);
    if (g.reverted) {
      ++reverts;
      EXPECT_LT(g.photometric_initial, g.photometric_serving);
      EXPECT_FALSE(g.photometric_candidate < g.photometric_initial);
      serving_is_initial = true;
      continue;
    }
    // A lower mean error is accepted only with a consistent gain (min_gain_t).
    const bool lower = g.photometric_candidate < g.photometric_serving;
    EXPECT_TRUE(std::isfinite(g.gain_t)) << "step " << g.step;
    const bool consistent = g.gain_t >= c.adaptation.min_gain_t;
    EXPECT_EQ(g.accepted, lower && consistent) << "step " << g.step << ", t " << g.gain_t;
    inconsistent += lower && !consistent;
    if (g.accepted) serving_is_initial = false;
    accepted_worse += g.accepted && g.abs_rel_candidate > g.abs_rel_serving;
    rejected_better += !g.accepted && g.abs_rel_candidate < g.abs_rel_serving;
  }
  EXPECT_EQ(s.adaptation.reverts, reverts);
  EXPECT_EQ(s.adaptation.rejected_inconsistent, inconsistent);
  EXPECT_GT(c.adaptation.min_gain_t, 0) << "the default judges consistency";
  EXPECT_EQ(s.adaptation.accepted_worse, accepted_worse);
  EXPECT_EQ(s.adaptation.rejected_better, rejected_better);
}

TEST_F(PipelineRunTest, WindowsWithLossViewsWaitForTheNextKeyframes) {
  MappingPipelineConfig c = Config();
  c.adaptation.loss_views = 2;
  c.adaptation.max_input_width = 96;
  c.adaptation.max_input_height = 96;
  c.adaptation.audit = true;
  c.adaptation.holdout_every = 2;
  c.adaptation.holdout_size = 16;
  c.adaptation.validate_every = 2;
  std::vector<GuardDecision> d;
  const PipelineStats s = RunAndCheckTheGuard(c, *frames_, 10, &d);
  ASSERT_GT(s.inferences, 4);
  EXPECT_EQ(s.adaptation.skipped_windows, 0);
  // Every inferred keyframe's window but the last two, which wait for their loss views.
  EXPECT_EQ(s.adaptation.replay_size + s.adaptation.holdout_windows, s.inferences - 2);
  EXPECT_GT(s.adaptation.steps, 0);
  EXPECT_EQ(s.adaptation.rollbacks, 0) << s.adaptation.last_event;
  ASSERT_FALSE(d.empty()) << "the guard scores held-out windows on their loss views";
  for (const GuardDecision& g : d) {
    EXPECT_TRUE(std::isfinite(g.photometric_serving) && g.photometric_serving > 0);
    EXPECT_TRUE(std::isfinite(g.photometric_ground_truth)) << "the audit warps the loss views";
  }
  c.adaptation.loss_views = 15;
  EXPECT_THROW(c.Validate(), InputError);
}

// Self-training from the map: a window's targets are the pixels whose served depth agrees
// with at least two other keyframes'. On the rendered room (exact ground truth, audited) they
// cover part of the grid and are far more accurate than the served depth as a whole; with
// self_weight 0 the steps learn from them alone, and the weights move.
TEST_F(PipelineRunTest, SelfTrainingTargetsFromTheMapMatchTheGroundTruth) {
  MappingPipelineConfig c = SelfTrainingConfig();
  c.adaptation.self_weight = 0;
  std::vector<GuardDecision> d;
  const PipelineStats s = RunAndCheckTheGuard(c, *frames_, 12, &d);
  const AdaptationStats& a = s.adaptation;
  ASSERT_GT(a.target_windows, 2) << a.last_event;
  EXPECT_GT(a.target_coverage, 0.02);
  EXPECT_LT(a.target_coverage, 1.0);
  ASSERT_GT(a.target_audited_pixels, 50);
  EXPECT_LT(a.target_abs_rel, 0.05);
  EXPECT_LT(a.target_abs_rel, 0.5 * a.target_served_abs_rel)
      << "targets " << a.target_abs_rel << ", served " << a.target_served_abs_rel;
  EXPECT_GT(a.steps, 0);
  EXPECT_EQ(a.rollbacks, 0) << a.last_event;
  EXPECT_TRUE(std::isfinite(a.selftrain_loss) && a.selftrain_loss > 0) << a.selftrain_loss;
  EXPECT_GT(a.weights_version, 0) << "the steps on the targets alone move the weights";
  // Off: no targets.
  c.adaptation.selftrain_weight = 0;
  c.adaptation.self_weight = 1;
  const PipelineStats off = RunAndCheckTheGuard(c, *frames_, 8, &d);
  EXPECT_EQ(off.adaptation.target_windows, 0);
  c.adaptation.self_weight = 0;
  EXPECT_THROW(c.Validate(), InputError) << "a step must learn from something";
}

// Planes through the targets: the rendered room's walls, floor and furniture are planes, so
// planes fill part of the grid, and the filled targets (audited on their own) are nearer the
// ground truth than the served depth on the same pixels.
TEST_F(PipelineRunTest, PlanesThroughTheTargetsFillTheRoomsFlatSurfaces) {
  MappingPipelineConfig c = SelfTrainingConfig();
  std::vector<GuardDecision> d;
  const AdaptationStats without = RunAndCheckTheGuard(c, *frames_, 12, &d).adaptation;
  EXPECT_EQ(without.target_plane_coverage, 0);
  EXPECT_EQ(without.target_plane_audited_pixels, 0);
  c.adaptation.selftrain_plane_fill = true;
  const AdaptationStats a = RunAndCheckTheGuard(c, *frames_, 12, &d).adaptation;
  ASSERT_GT(a.target_windows, 2) << a.last_event;
  EXPECT_GT(a.target_plane_coverage, 0.01);
  ASSERT_GT(a.target_plane_audited_pixels, 50);
  EXPECT_LT(a.target_plane_abs_rel, 0.1);
  EXPECT_LT(a.target_plane_abs_rel, a.target_plane_served_abs_rel)
      << "planes " << a.target_plane_abs_rel << ", served there " << a.target_plane_served_abs_rel;
  c.adaptation.selftrain_plane_max_residual = 0;
  EXPECT_THROW(c.Validate(), InputError);
}

// A pose jump (a relocalisation or odometry reset: every pose after frame 6 offset by 100 m in
// the world) starts a new segment: no window pairs a keyframe with one from before the jump,
// so no point lands between the two, and mapping resumes at the new pose. map_reset_on_jump
// clears what was mapped before instead.
TEST_F(PipelineRunTest, APoseJumpStartsANewSegmentThatIsNeverPairedWithTheOld) {
  std::vector<Frame> frames(frames_->begin(), frames_->begin() + 13);
  for (size_t i = 7; i < frames.size(); ++i) {
    frames[i].T_world_cam.translation() += Eigen::Vector3d(100, 0, 0);
  }
  for (const bool reset : {false, true}) {
    SCOPED_TRACE(reset ? "map_reset_on_jump" : "keep the map");
    MappingPipelineConfig c = Config();
    c.adaptation.enabled = false;
    c.keyframes.map_reset_on_jump = reset;
    MappingPipeline p(c);
    std::mutex m;
    std::vector<KeyframeOutput> outputs;
    p.SetOutputCallback([&](const KeyframeOutput& o) {
      std::lock_guard<std::mutex> lock(m);
      outputs.push_back(o);
    });
    p.Start();
    for (const Frame& f : frames) p.AddFrame(f);
    p.Flush();
    const PipelineStats s = p.stats();
    const PointCloud map = p.map().SnapshotPoints();
    p.Stop();
    EXPECT_EQ(s.pose_jumps, 1);
    EXPECT_NE(s.last_pose_jump.find("pose jump at"), std::string::npos) << s.last_pose_jump;
    // The first keyframe and the first after the jump have no neighbours.
    EXPECT_EQ(s.keyframes_without_neighbours, 2);
    int before = 0, after = 0;
    for (const KeyframeOutput& o : outputs) {
      const bool late = o.T_world_cam.translation().x() > 50;
      (late ? after : before) += 1;
      for (int64_t id : o.neighbour_ids) {
        bool neighbour_late = false;
        for (const KeyframeOutput& q : outputs) {
          if (q.keyframe_id == id) neighbour_late = q.T_world_cam.translation().x() > 50;
        }
        // A neighbour not among the outputs is the segment's first keyframe: same side.
        if (std::any_of(outputs.begin(), outputs.end(),
                        [&](const KeyframeOutput& q) { return q.keyframe_id == id; })) {
          EXPECT_EQ(neighbour_late, late) << "keyframe " << o.keyframe_id << " paired with " << id;
        }
      }
    }
    EXPECT_GT(before, 0);
    EXPECT_GT(after, 0);
    ASSERT_FALSE(map.points.empty());
    // No point between the two places; with the reset, only the new place.
    int near_old = 0, near_new = 0, between = 0;
    for (const auto& pt : map.points) {
      const double x = pt.x() - frames[0].T_world_cam.translation().x();
      if (x < 30) {
        ++near_old;
      } else if (x > 70) {
        ++near_new;
      } else {
        ++between;
      }
    }
    EXPECT_EQ(between, 0);
    EXPECT_GT(near_new, 0);
    if (reset) {
      EXPECT_EQ(near_old, 0);
    } else {
      EXPECT_GT(near_old, 0);
    }
  }
  MappingPipelineConfig bad = Config();
  bad.keyframes.pose_jump_max_speed = -1;
  EXPECT_THROW(bad.Validate(), InputError);
}

TEST_F(PipelineRunTest, WindowsWaitingForLossViewsAreDroppedWhenAdaptationIsTurnedOff) {
  MappingPipelineConfig c = Config();
  c.adaptation.loss_views = 2;
  c.adaptation.max_input_width = 96;
  c.adaptation.max_input_height = 96;
  c.adaptation.holdout_size = 16;  // every window counted, none pushed out
  MappingPipeline p(c);
  p.Start();
  auto run = [&](size_t from, size_t to) {
    for (size_t i = from; i < to; ++i) p.AddFrame(frames_->at(i));
    p.Flush();
    return p.stats();
  };
  const PipelineStats before = run(0, 6);
  ASSERT_GT(before.inferences, 2);
  const int64_t windows_before = before.adaptation.replay_size + before.adaptation.holdout_windows;
  EXPECT_EQ(windows_before, before.inferences - 2) << "the last two wait for their loss views";
  p.SetAdaptationEnabled(false);
  const PipelineStats paused = run(6, 9);
  ASSERT_GT(paused.inferences, before.inferences);
  EXPECT_EQ(paused.adaptation.replay_size + paused.adaptation.holdout_windows, windows_before);
  p.SetAdaptationEnabled(true);
  const PipelineStats after = run(9, 14);
  p.Stop();
  const int64_t inferred_after = after.inferences - paused.inferences;
  ASSERT_GT(inferred_after, 2);
  // The two windows that waited before the pause never get keyframes from after it.
  EXPECT_EQ(after.adaptation.replay_size + after.adaptation.holdout_windows,
            windows_before + inferred_after - 2);
}

// Runs `frames` through a pipeline with `c` (adaptation off); its outputs in keyframe order.
std::vector<KeyframeOutput> RunFrames(MappingPipelineConfig c, const std::vector<Frame>& frames,
                                      PipelineStats* stats) {
  c.adaptation.enabled = false;
  MappingPipeline p(c);
  std::mutex m;
  std::vector<KeyframeOutput> outputs;
  p.SetOutputCallback([&](const KeyframeOutput& o) {
    std::lock_guard<std::mutex> lock(m);
    outputs.push_back(o);
  });
  p.Start();
  for (const Frame& f : frames) p.AddFrame(f);
  p.Flush();
  *stats = p.stats();
  p.Stop();
  return outputs;
}

// The same frames in a world scaled by `scale` about its origin: the same images, depths and
// translations times `scale`.
std::vector<Frame> ScaledWorld(const std::vector<Frame>& frames, double scale) {
  std::vector<Frame> out;
  for (const Frame& f : frames) {
    Frame g = f;
    g.T_world_cam.translation() *= scale;
    g.depth_gt = f.depth_gt * scale;
    out.push_back(g);
  }
  return out;
}

TEST_F(PipelineRunTest, SceneRangeFitsTheRoomAndWidensAfterAJump) {
  // The checkpoint's range and plane step, whatever the default weights were trained with;
  // planes at that step ("spacing"), as for weights trained on one fixed range.
  const MvsNetConfig net = ReadCheckpointInfo(test::DefaultModelFile()).config;
  const double lo = net.depth_min, hi = net.depth_max;
  const size_t planes = static_cast<size_t>(net.num_depths);
  MappingPipelineConfig c = Config();
  c.depth_range.planes = "spacing";
  c.depth_range.margin = 0.25;     // a tight margin: the fit itself is what is tested
  c.windows.min_parallax_deg = 0;  // the range alone
  c.integrate_map = false;
  // The room at 0.6 of its size (0.9..2.7 m), then the same frames 10 m away (as after a
  // relocalisation: no inferred keyframe near the new view).
  const double scale = 0.6;
  c.keyframes.min_translation *= scale;
  c.windows.min_baseline *= scale;
  const std::vector<Frame> room =
      ScaledWorld(std::vector<Frame>(frames_->begin(), frames_->begin() + 8), scale);
  std::vector<Frame> frames = room;
  for (const Frame& f : std::vector<Frame>(room.begin(), room.begin() + 4)) {
    Frame g = f;
    g.stamp_ns += StampFromSeconds(100);
    g.T_world_cam.translation() += Eigen::Vector3d(10, 0, 0);
    frames.push_back(g);
  }
  PipelineStats s;
  const std::vector<KeyframeOutput> outputs = RunFrames(c, frames, &s);
  ASSERT_GE(outputs.size(), 9u);
  float gt_lo = 1e9f, gt_hi = 0;
  for (const auto& o : outputs) {
    for (auto it = o.depth_gt.begin<float>(); it != o.depth_gt.end<float>(); ++it) {
      if (*it > 0) gt_lo = std::min(gt_lo, *it), gt_hi = std::max(gt_hi, *it);
    }
  }
  std::cout << "ground truth " << gt_lo << ".." << gt_hi << " m\n";
  size_t jump = 0;  // the first output after the jump
  while (jump < outputs.size() && outputs[jump].stamp_ns < StampFromSeconds(100)) ++jump;
  ASSERT_GE(jump, 4u);
  ASSERT_LT(jump + 1, outputs.size());
  for (size_t i = 0; i < outputs.size(); ++i) {
    const KeyframeOutput& o = outputs[i];
    int64_t gt = 0, inside = 0;
    for (auto it = o.depth_gt.begin<float>(); it != o.depth_gt.end<float>(); ++it) {
      gt += *it > 0;
      inside += *it >= o.depth_min && *it <= o.depth_max;
    }
    const double contained = static_cast<double>(inside) / std::max<int64_t>(1, gt);
    std::cout << "keyframe " << o.keyframe_id << ": " << o.depth_min << ".." << o.depth_max
              << " m (" << 100 * contained << " % of the ground truth), " << o.depth_range_source
              << "\n";
    // Uniform in inverse depth with the checkpoint's step (its D planes over its range): fewer
    // planes (a multiple of 8, >= 16) for a narrower range.
    const size_t d = o.depth_hypotheses.size();
    ASSERT_GE(d, 16u);
    ASSERT_LE(d, planes);
    EXPECT_EQ(d % 8, 0u);
    EXPECT_DOUBLE_EQ(o.depth_hypotheses.front(), o.depth_min);
    EXPECT_DOUBLE_EQ(o.depth_hypotheses.back(), o.depth_max);
    const double step = (1 / lo - 1 / hi) / static_cast<double>(planes - 1);
    EXPECT_NEAR(1 / o.depth_hypotheses[0] - 1 / o.depth_hypotheses[1], step, 1e-6);
    EXPECT_NEAR(1 / o.depth_hypotheses[d - 2] - 1 / o.depth_hypotheses[d - 1], step, 1e-6);
    const bool wide = i == 0 || i == jump;  // no inferred keyframe near it yet
    if (wide) {
      EXPECT_EQ(d, planes);
      EXPECT_DOUBLE_EQ(o.depth_min, lo);
      EXPECT_DOUBLE_EQ(o.depth_max, hi);
      EXPECT_NE(o.depth_range_source.find("checkpoint (no inferred keyframe"), std::string::npos)
          << o.depth_range_source;
    } else if (i >= 2 && i != jump + 1) {
      EXPECT_EQ(o.depth_range_source, "scene");
      // The room, not the checkpoint's range: within a factor of 2 of the ground truth's ends
      // (the predicted depth the range is fitted to errs by more than the margin at times).
      EXPECT_GE(o.depth_min, gt_lo / 2);
      EXPECT_LE(o.depth_max, 2 * gt_hi);
      EXPECT_GE(contained, 0.95);
      EXPECT_LT(d, planes);
    }
  }
  EXPECT_GE(s.ranges_wide, 2);
  EXPECT_GE(s.ranges_fitted, static_cast<int64_t>(outputs.size()) - 4);
  EXPECT_EQ(s.ranges_fitted + s.ranges_wide, s.inferences);
}

// Weights trained on each sample's own range get all D planes over every fitted range, the
// checkpoint's range only for the first, wide pass.
TEST_F(PipelineRunTest, PerSampleRangeWeightsSpreadAllPlanesOverTheFittedRange) {
  CheckpointInfo info;
  AdaptiveMvsNet net = LoadCheckpoint(test::DefaultModelFile(), torch::kCPU, &info);
  const double lo = info.config.depth_min, hi = info.config.depth_max;
  const size_t planes = static_cast<size_t>(info.config.num_depths);
  info.config.per_sample_range = true;
  const fs::path weights = fs::path(test::MakeScratchDir("amvs_per_sample")) / "per_sample.pt";
  SaveCheckpoint(weights.string(), *net, info);
  MappingPipelineConfig c = Config();
  c.model_path = weights.string();
  c.adaptation.enabled = false;
  c.windows.min_parallax_deg = 0;
  PipelineStats s;
  const std::vector<KeyframeOutput> outputs =
      RunFrames(c, std::vector<Frame>(frames_->begin(), frames_->begin() + 8), &s);
  fs::remove_all(weights.parent_path());
  ASSERT_GE(outputs.size(), 4u);
  int fitted = 0;
  for (const auto& o : outputs) {
    ASSERT_EQ(o.depth_hypotheses.size(), planes) << o.depth_range_source;
    if (o.depth_range_source != "scene") continue;
    ++fitted;
    EXPECT_LT(1 / o.depth_min - 1 / o.depth_max, 0.5 * (1 / lo - 1 / hi));  // narrower
    EXPECT_DOUBLE_EQ(o.depth_hypotheses.front(), o.depth_min);
  }
  EXPECT_GE(fitted, 2);
}

TEST_F(PipelineRunTest, ExplicitAndCheckpointRangesAreHonoured) {
  const std::vector<Frame> frames(frames_->begin(), frames_->begin() + 6);
  MappingPipelineConfig c = Config();
  c.windows.min_parallax_deg = 0;
  c.depth_min = 0.5;  // fixed, in the default (scene) mode as well
  c.depth_max = 6;
  PipelineStats s;
  std::vector<KeyframeOutput> outputs = RunFrames(c, frames, &s);
  ASSERT_GE(outputs.size(), 3u);
  for (const auto& o : outputs) {
    EXPECT_DOUBLE_EQ(o.depth_min, 0.5);
    EXPECT_DOUBLE_EQ(o.depth_max, 6);
    EXPECT_EQ(o.depth_range_source, "fixed");
  }
  EXPECT_EQ(s.ranges_fitted + s.ranges_wide, 0);
  c.depth_min = c.depth_max = 0;
  c.depth_range.mode = "checkpoint";
  outputs = RunFrames(c, frames, &s);
  ASSERT_GE(outputs.size(), 3u);
  const MvsNetConfig net = ReadCheckpointInfo(test::DefaultModelFile()).config;
  for (const auto& o : outputs) {
    EXPECT_DOUBLE_EQ(o.depth_min, net.depth_min);
    EXPECT_DOUBLE_EQ(o.depth_max, net.depth_max);
    EXPECT_EQ(o.depth_range_source, "checkpoint");
  }
}

TEST_F(PipelineRunTest, AWindowWithoutParallaxIsWithheldAndCounted) {
  MappingPipelineConfig c = Config();
  c.integrate_map = true;
  // Let a neighbour at the same centre into the window (the defaults would skip it).
  c.windows.min_baseline = 0;
  c.windows.view_selection.min_triangulation_angle_deg = 0;
  ASSERT_DOUBLE_EQ(c.windows.min_parallax_deg, 1.0);
  // The camera turns in place (5 degrees about its centre), then moves as before.
  std::vector<Frame> frames = {frames_->front()};
  Frame turned = frames_->front();
  turned.stamp_ns += StampFromSeconds(0.05);
  turned.T_world_cam.linear() =
      turned.T_world_cam.linear() *
      Eigen::AngleAxisd(5 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  frames.push_back(turned);
  for (size_t i = 1; i < 7; ++i) {
    Frame g = frames_->at(i);
    g.stamp_ns += StampFromSeconds(0.1);
    frames.push_back(g);
  }
  PipelineStats s;
  const std::vector<KeyframeOutput> outputs = RunFrames(c, frames, &s);
  ASSERT_GE(outputs.size(), 5u);
  const KeyframeOutput& rotation = outputs.front();  // keyframe 1: its only neighbour is 0
  EXPECT_EQ(rotation.keyframe_id, 1);
  EXPECT_NEAR(rotation.parallax_deg, 0.0, 1e-6);
  EXPECT_NE(rotation.withheld.find("no parallax"), std::string::npos) << rotation.withheld;
  EXPECT_EQ(cv::countNonZero(rotation.depth), 0);
  EXPECT_EQ(cv::countNonZero(rotation.confidence), 0);
  EXPECT_TRUE(rotation.cloud.empty());
  EXPECT_EQ(rotation.depth.size(), outputs.back().depth.size());
  int published = 0;
  for (size_t i = 1; i < outputs.size(); ++i) {
    const KeyframeOutput& o = outputs[i];
    std::cout << "keyframe " << o.keyframe_id << ": parallax " << o.parallax_deg << " deg at "
              << o.scene_depth << " m" << (o.withheld.empty() ? "" : ", withheld") << "\n";
    EXPECT_EQ(o.withheld.empty(), o.parallax_deg >= 1.0);
    if (!o.withheld.empty()) continue;
    ++published;
    EXPECT_GT(cv::countNonZero(o.depth), o.depth.total() / 2);
    EXPECT_FALSE(o.cloud.empty());
  }
  EXPECT_GE(published, 4);
  EXPECT_EQ(s.keyframes_withheld, static_cast<int64_t>(outputs.size()) - published);
  EXPECT_EQ(s.inferences, published);
  EXPECT_NE(s.last_withheld.find("keyframe"), std::string::npos);
}

TEST_F(PipelineRunTest, TheFastPathTakesEachWindowsOwnHypotheses) {
  // The fast network reads depth_values per call and per batch row: two windows with two
  // ranges, alone and stacked, give the reference network's depth for each.
  CheckpointInfo info;
  AdaptiveMvsNet net = LoadCheckpoint(test::DefaultModelFile(), torch::kCPU, &info);
  net->eval();
  const FusedMvsNet folded(*net);
  std::vector<MvsInput> inputs;
  for (const auto& [lo, hi] : {std::pair<double, double>{0.3, 20}, {0.8, 3.5}}) {
    MultiViewSample s;
    for (int i : {4, 2, 6}) {
      ViewData v;
      v.image = frames_->at(i).image;
      v.camera = frames_->at(i).camera;
      v.T_world_cam = frames_->at(i).T_world_cam;
      s.views.push_back(v);
    }
    s.depth_hypotheses = SampleDepthHypotheses(lo, hi, 16, DepthSampling::kUniformInverseDepth);
    inputs.push_back(SampleToInput(s, -1, torch::kCPU));
  }
  const MvsOutput both = folded.forward(StackInputs(inputs));
  for (int b = 0; b < 2; ++b) {
    MvsOutput ref;
    {
      c10::InferenceMode guard;
      ref = net->forward(inputs[b]);
    }
    const MvsOutput alone = folded.forward(inputs[b]);
    const double range =
        inputs[b].depth_values.max().item<double>() - inputs[b].depth_values.min().item<double>();
    EXPECT_LT((alone.depth - ref.depth).abs().max().item<double>(), 1e-4 * range);
    EXPECT_LT((both.depth[b] - ref.depth[0]).abs().max().item<double>(), 1e-4 * range);
    const double lo = inputs[b].depth_values.min().item<double>();
    EXPECT_GE(alone.depth.min().item<double>(), lo - 1e-4);
  }
  EXPECT_GT((both.depth[0] - both.depth[1]).abs().mean().item<double>(), 0.01);
}

}  // namespace
}  // namespace adaptive_mvs
