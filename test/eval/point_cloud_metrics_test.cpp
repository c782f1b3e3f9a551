#include "adaptive_mvs/eval/point_cloud_metrics.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/eval/dtu_observability.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

// n x n grid on the plane z = z0 with spacing h, x in [0, (n-1) h].
std::vector<Eigen::Vector3f> Grid(int n, float h, float z0 = 0, int max_i = -1) {
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < n; ++i) {
    if (max_i >= 0 && i > max_i) continue;
    for (int j = 0; j < n; ++j) pts.emplace_back(i * h, j * h, z0);
  }
  return pts;
}

TEST(PointCloudMetricsTest, PlaneOffsetByAKnownDistance) {
  const auto gt = Grid(100, 0.01f);
  const auto est = Grid(100, 0.01f, 0.003f);
  PointCloudMetricsConfig config;
  config.cap = 0.02;
  config.thresholds = {0.002, 0.005};
  const PointCloudMetrics m = EvaluatePointClouds(est, gt, config);
  EXPECT_NEAR(m.accuracy, 0.003, 1e-6);
  EXPECT_NEAR(m.completeness, 0.003, 1e-6);
  EXPECT_NEAR(m.overall, 0.003, 1e-6);
  EXPECT_EQ(m.est_points, 10000u);
  EXPECT_EQ(m.est_below_cap, 10000u);
  EXPECT_DOUBLE_EQ(m.precision[0], 0.0);
  EXPECT_DOUBLE_EQ(m.recall[0], 0.0);
  EXPECT_DOUBLE_EQ(m.precision[1], 1.0);
  EXPECT_DOUBLE_EQ(m.fscore[1], 1.0);

  // A cap below the offset leaves nothing in the means.
  config.cap = 0.001;
  const PointCloudMetrics capped = EvaluatePointClouds(est, gt, config);
  EXPECT_EQ(capped.est_below_cap, 0u);
  EXPECT_DOUBLE_EQ(capped.accuracy, 0.0);
}

TEST(PointCloudMetricsTest, MissingPartLowersCompletenessAndRecall) {
  const int n = 50;
  const float h = 0.1f;
  const auto gt = Grid(n, h);
  const int kept_columns = 30;  // i = 0 .. 29 kept, 30 .. 49 missing
  const auto est = Grid(n, h, 0, kept_columns - 1);
  PointCloudMetricsConfig config;
  config.cap = 1.05;  // the missing columns at distance 0.1 .. 1.0 count, 1.1 .. 2.0 do not
  config.thresholds = {0.05};
  const PointCloudMetrics m = EvaluatePointClouds(est, gt, config);
  EXPECT_NEAR(m.accuracy, 0.0, 1e-7);
  EXPECT_DOUBLE_EQ(m.precision[0], 1.0);
  EXPECT_NEAR(m.recall[0], 30.0 / 50.0, 1e-12);
  EXPECT_NEAR(m.fscore[0], 2 * 0.6 / 1.6, 1e-12);
  // Hand computation: 30 columns at distance 0, 10 columns at 0.1 .. 1.0 below the cap,
  // 10 columns beyond it; the mean over the 40 counted columns.
  double sum = 0;
  for (int k = 1; k <= 10; ++k) sum += k * 0.1;
  EXPECT_EQ(m.gt_below_cap, 40u * n);
  EXPECT_NEAR(m.completeness, sum * n / (40.0 * n), 1e-5);
  EXPECT_NEAR(m.overall, m.completeness / 2, 1e-7);
}

TEST(PointCloudMetricsTest, ThinningAndNonFinitePoints) {
  auto gt = Grid(20, 0.01f);
  auto est = gt;
  est.insert(est.end(), gt.begin(), gt.end());  // every point twice
  est.emplace_back(NAN, 0, 0);
  PointCloudMetricsConfig config;
  config.thin_spacing = 0.005;
  const PointCloudMetrics m = EvaluatePointClouds(est, gt, config);
  EXPECT_EQ(m.est_points, 800u);  // the NaN dropped
  EXPECT_EQ(m.est_used, 400u);    // duplicates thinned away
  EXPECT_EQ(m.gt_used, 400u);
  EXPECT_THROW(EvaluatePointClouds({}, gt, config), InputError);
  config.cap = 0;
  EXPECT_THROW(EvaluatePointClouds(est, gt, config), InputError);
}

// Outliers far beyond any metric map (1e30: their squared distance overflows; near the float
// maximum the search tree fails) are refused with the cloud named, not scored as matches.
TEST(PointCloudMetricsTest, AbsurdCoordinatesAreRefusedWithTheCloudNamed) {
  const auto gt = Grid(20, 0.01f);
  auto est = gt;
  for (int i = 0; i < 100; ++i) est.emplace_back(1e30f, 0, 0);
  PointCloudMetricsConfig config;
  config.thresholds = {0.005};
  config.estimate_name = "fused.ply";
  try {
    EvaluatePointClouds(est, gt, config);
    FAIL() << "1e30 outliers accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("fused.ply"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("100 of 500 points"), std::string::npos) << e.what();
  }
  auto far_gt = gt;
  far_gt.emplace_back(3e38f, 3e38f, 3e38f);
  EXPECT_THROW(EvaluatePointClouds(gt, far_gt, config), InputError);
  // Far but metric (10 km) is scored as it is: an outlier, not a match.
  auto outlier = gt;
  outlier.emplace_back(1e4f, 0, 0);
  const PointCloudMetrics m = EvaluatePointClouds(outlier, gt, config);
  EXPECT_LT(m.precision[0], 1.0);
}

TEST(PointCloudMetricsTest, DtuObservabilityRestrictsTheMeans) {
  const fs::path dir = test::MakeScratchDir("amvs_obs");
  DtuObservability obs;
  obs.res = 1.0;
  obs.bb_min = Eigen::Vector3d(0, 0, 0);
  obs.dims = Eigen::Vector3i(4, 2, 2);
  obs.mask = {1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0};  // voxel x index 0, 1 observable
  obs.has_plane = true;
  obs.plane = Eigen::Vector4d(0, 0, 1, -0.5);  // z > 0.5 is "above the table"
  const std::string path = (dir / "o.obsmask").string();
  WriteDtuObservability(path, obs);
  const DtuObservability r = ReadDtuObservability(path);
  EXPECT_TRUE(r.Observable(Eigen::Vector3f(1.2f, 0.9f, 0.f)));
  EXPECT_FALSE(r.Observable(Eigen::Vector3f(2.2f, 0.f, 0.f)));
  EXPECT_FALSE(r.Observable(Eigen::Vector3f(-0.6f, 0.f, 0.f)));
  EXPECT_TRUE(r.AbovePlane(Eigen::Vector3f(0, 0, 1)));
  EXPECT_FALSE(r.AbovePlane(Eigen::Vector3f(0, 0, 0)));

  // Estimate: one good point in the mask, one bad point outside it (ignored for accuracy).
  const std::vector<Eigen::Vector3f> est = {{1, 0, 1}, {3, 0, 1.4f}};
  const std::vector<Eigen::Vector3f> gt = {{1, 0, 1}, {3, 0, 1}, {0, 0, 0}};
  PointCloudMetricsConfig config;
  config.cap = 10;
  const PointCloudMetrics m = EvaluatePointClouds(est, gt, config, &r);
  EXPECT_EQ(m.est_used, 1u);
  EXPECT_NEAR(m.accuracy, 0.0, 1e-6);
  EXPECT_EQ(m.gt_used, 2u);  // (0,0,0) is below the plane
  EXPECT_NEAR(m.completeness, 0.2, 1e-6);

  // Malformed files.
  std::ofstream(dir / "bad1.obsmask") << "hello\n";
  EXPECT_THROW(ReadDtuObservability((dir / "bad1.obsmask").string()), InputError);
  std::ofstream(dir / "bad2.obsmask") << "amvs_dtu_obsmask 1\nres 1\nbb_min 0 0 0\ndims 4 4 4\n"
                                         "end_header\nabc";
  try {
    ReadDtuObservability((dir / "bad2.obsmask").string());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated mask"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace adaptive_mvs
