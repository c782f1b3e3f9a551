#include "adaptive_mvs/fusion/plane_fill.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <opencv2/core.hpp>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

// The depth of the plane n . X = 1 (camera frame) seen by a pinhole camera, at pixel (u, v).
double PlaneZ(double u, double v, const double n[3]) {
  const double fx = 60, fy = 60, cx = 32, cy = 24;
  const double rx = (u - cx) / fx, ry = (v - cy) / fy;
  return 1.0 / (n[0] * rx + n[1] * ry + n[2]);
}

// A 64 x 48 depth map of `surface`, with a point only where `keep` says.
cv::Mat Sparse(const std::function<double(int, int)>& surface,
               const std::function<bool(int, int)>& keep) {
  cv::Mat d = cv::Mat::zeros(48, 64, CV_32FC1);
  for (int y = 0; y < d.rows; ++y) {
    for (int x = 0; x < d.cols; ++x) {
      if (keep(x, y)) d.at<float>(y, x) = static_cast<float>(surface(x, y));
    }
  }
  return d;
}

// The largest relative error of a filled pixel against `surface`.
double WorstFill(const PlaneFillResult& r, const std::function<double(int, int)>& surface) {
  double worst = 0;
  for (int y = 0; y < r.depth.rows; ++y) {
    for (int x = 0; x < r.depth.cols; ++x) {
      if (!r.filled.at<uint8_t>(y, x)) continue;
      const double z = surface(x, y);
      worst = std::max(worst, std::fabs(r.depth.at<float>(y, x) - z) / z);
    }
  }
  return worst;
}

const double kTilted[3] = {0.1, -0.25, 0.4};  // a floor-like plane, 1.6-4 m away

TEST(PlaneFill, ATiltedPlaneIsFilledExactlyFromSparsePoints) {
  auto surface = [](int x, int y) { return PlaneZ(x, y, kTilted); };
  const cv::Mat in = Sparse(surface, [](int x, int y) { return x % 3 == 0 && y % 3 == 0; });
  const PlaneFillResult r = FillPlanes(in, PlaneFillConfig{});
  EXPECT_GT(r.planes, 0);
  const int points = cv::countNonZero(in);
  EXPECT_EQ(r.filled_pixels + points, 64 * 48) << "every empty pixel lies on the plane";
  EXPECT_EQ(cv::countNonZero(r.filled), r.filled_pixels);
  EXPECT_LT(WorstFill(r, surface), 1e-4);
  // The points themselves are kept as they were.
  cv::Mat kept;
  r.depth.copyTo(kept, in > 0);
  EXPECT_EQ(cv::norm(kept, in, cv::NORM_INF), 0);
}

// A step of 30 % in depth inside a tile: the tile and its halves that hold both sides fail,
// the ones on one side are filled, and no filled pixel lies off the true surface.
TEST(PlaneFill, NeverFillsAcrossADepthStep) {
  const double far[3] = {0, 0, 1.0 / 3}, near[3] = {0, 0, 1.0 / 2.3};
  auto surface = [&](int x, int y) { return PlaneZ(x, y, x < 20 ? far : near); };
  const PlaneFillResult r =
      FillPlanes(Sparse(surface, [](int x, int y) { return (x + 2 * y) % 4 == 0; }), {});
  EXPECT_GT(r.filled_pixels, 0);
  EXPECT_LT(WorstFill(r, surface), 1e-4);
  for (int y = 0; y < 32; ++y) {  // the 8-pixel column of tiles [16, 24) holds the step
    for (int x = 16; x < 24; ++x) EXPECT_EQ(r.filled.at<uint8_t>(y, x), 0) << x << "," << y;
  }
}

TEST(PlaneFill, NeedsPointsSpreadOverTheTileAndOnOnePlane) {
  auto surface = [](int x, int y) { return PlaneZ(x, y, kTilted); };
  // Rows of points 16 apart (edges) do not fix a plane: a 16-pixel tile holds one row.
  EXPECT_EQ(FillPlanes(Sparse(surface, [](int, int y) { return y % 16 == 5; }), {}).filled_pixels,
            0);
  // Points along a diagonal edge, and along the other diagonal, do not fix one either.
  EXPECT_EQ(FillPlanes(Sparse(surface, [](int x, int y) { return x == y; }), {}).filled_pixels, 0);
  EXPECT_EQ(FillPlanes(Sparse(surface, [](int x, int y) { return x + y == 40; }), {}).filled_pixels,
            0);
  // Too few points.
  EXPECT_EQ(FillPlanes(Sparse(surface, [](int x, int y) { return x % 8 == 0 && y % 8 == 0; }), {})
                .filled_pixels,
            0);
  // Points 5 % off a plane (a bumpy surface) at the 2 % bound: no plane; at 10 %: planes.
  auto bumpy = [&](int x, int y) { return surface(x, y) * (1 + 0.05 * (((x + y) % 2) ? 1 : -1)); };
  auto keep = [](int x, int y) { return (x + y) % 3 == 0; };
  EXPECT_EQ(FillPlanes(Sparse(bumpy, keep), {}).filled_pixels, 0);
  PlaneFillConfig loose;
  loose.max_residual = 0.1;
  EXPECT_GT(FillPlanes(Sparse(bumpy, keep), loose).filled_pixels, 0);
}

TEST(PlaneFill, SaysWhatIsWrongWithItsInput) {
  PlaneFillConfig c;
  c.max_residual = 0;
  try {
    FillPlanes(cv::Mat::zeros(8, 8, CV_32FC1), c);
    ADD_FAILURE() << "no error for max_residual 0";
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), "max_residual");
  }
  c = PlaneFillConfig{};
  c.max_tile = 4;  // below min_tile
  EXPECT_THROW(FillPlanes(cv::Mat::zeros(8, 8, CV_32FC1), c), InputError);
  EXPECT_THROW(FillPlanes(cv::Mat::zeros(8, 8, CV_64FC1), {}), InputError);
  const PlaneFillResult empty = FillPlanes(cv::Mat(), {});
  EXPECT_TRUE(empty.depth.empty());
  EXPECT_EQ(empty.filled_pixels, 0);
  // No points: nothing filled.
  EXPECT_EQ(FillPlanes(cv::Mat::zeros(48, 64, CV_32FC1), {}).filled_pixels, 0);
}

}  // namespace
}  // namespace adaptive_mvs
