#include "adaptive_mvs/geometry/view_selection.h"

#include <gtest/gtest.h>

#include <cmath>

#include "adaptive_mvs/geometry/pose.h"

namespace adaptive_mvs {
namespace {

const PinholeCamera kCam(500, 500, 319.5, 239.5, 640, 480);

// Camera at x = `x` looking at the point (0, 0, depth) from the origin's plane.
Eigen::Isometry3d CameraAt(double x, double depth = 2.0) {
  return LookAt({x, 0, 0}, {0, 0, depth}, {0, -1, 0});
}

TEST(ViewSelectionTest, TriangulationScorePrefersFiveDegrees) {
  // One point at distance 2 m; a baseline b gives an angle of about b / 2 rad.
  const std::vector<Eigen::Vector3d> point = {{0, 0, 2}};
  auto score_at = [&](double deg) {
    const double b = 2 * 2.0 * std::tan(deg / 2 * M_PI / 180);
    return TriangulationScore({-b / 2, 0, 0}, {b / 2, 0, 0}, point);
  };
  EXPECT_NEAR(score_at(5), 1.0, 1e-6);
  EXPECT_LT(score_at(2), 0.02);  // narrow side falls off fast (sigma 1 deg)
  EXPECT_GT(score_at(12), 0.7);  // wide side slowly (sigma 10 deg)
  EXPECT_LT(score_at(40), 0.05);
  // More shared points, more score.
  const std::vector<Eigen::Vector3d> points = {{0, 0, 2}, {0.1, 0, 2}, {0, 0.1, 2}};
  EXPECT_GT(TriangulationScore({-0.09, 0, 0}, {0.09, 0, 0}, points),
            TriangulationScore({-0.09, 0, 0}, {0.09, 0, 0}, point));
}

TEST(ViewSelectionTest, PoseScoreRanksBaselinesAndRejectsOppositeViews) {
  const Eigen::Isometry3d ref = CameraAt(0);
  EXPECT_LT(PoseScore(kCam, ref, kCam, ref, 2.0), 1e-4);                // no baseline, no depth
  const double good = PoseScore(kCam, ref, kCam, CameraAt(0.18), 2.0);  // ~5 degrees
  const double tiny = PoseScore(kCam, ref, kCam, CameraAt(0.02), 2.0);
  const double far = PoseScore(kCam, ref, kCam, CameraAt(2.5), 2.0);
  EXPECT_GT(good, 0.5);
  EXPECT_GT(good, 10 * tiny);
  EXPECT_GT(good, far);
  const Eigen::Isometry3d opposite = LookAt({0, 0, 4}, {0, 0, 2}, {0, -1, 0});
  EXPECT_EQ(PoseScore(kCam, ref, kCam, opposite, 2.0), 0.0);
  // A camera looking away sees none of the reference's scene.
  const Eigen::Isometry3d away = LookAt({0.2, 0, 0}, {5, 0, 0.5}, {0, -1, 0});
  EXPECT_LT(PoseScore(kCam, ref, kCam, away, 2.0), 0.05);
}

TEST(ViewSelectionTest, ForwardMotionStillTriangulates) {
  // A robot driving forward: the image centre does not triangulate, the periphery does.
  const Eigen::Isometry3d ref = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d ahead = Eigen::Isometry3d::Identity();
  ahead.translation() = Eigen::Vector3d(0, 0, 0.4);
  Eigen::Isometry3d barely = Eigen::Isometry3d::Identity();
  barely.translation() = Eigen::Vector3d(0, 0, 0.1);
  EXPECT_GT(PoseScore(kCam, ref, kCam, ahead, 3.0), 0.01);
  EXPECT_GT(PoseScore(kCam, ref, kCam, ahead, 3.0), 10 * PoseScore(kCam, ref, kCam, barely, 3.0));
  // Pure rotation about the centre never triangulates.
  Eigen::Isometry3d turned = Eigen::Isometry3d::Identity();
  turned.linear() = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY()).toRotationMatrix();
  EXPECT_EQ(PoseScore(kCam, ref, kCam, turned, 3.0), 0.0);
}

TEST(ViewSelectionTest, SelectTopViewsSortsAndSkips) {
  const auto top = SelectTopViews({0.5, 0.0, 2.0, 1.0, 3.0}, 3, 4);
  ASSERT_EQ(top.size(), 3u);
  EXPECT_EQ(top[0].first, 2);
  EXPECT_EQ(top[1].first, 3);
  EXPECT_EQ(top[2].first, 0);
  EXPECT_EQ(SelectTopViews({0.0, 0.0}, 2).size(), 0u);
}

}  // namespace
}  // namespace adaptive_mvs
