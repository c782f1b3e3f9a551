#include "adaptive_mvs/geometry/warping.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "adaptive_mvs/geometry/pose.h"

namespace adaptive_mvs {
namespace {

constexpr int kW = 64, kH = 48;

// Smooth texture on the plane z = plane_depth of the reference camera, as a function of the
// plane's metric coordinates (x, y): bilinear sampling of it is nearly exact.
double Texture(double x, double y, int channel) {
  return 0.5 + 0.2 * std::sin(9.0 * x + 2.0 * channel) * std::cos(7.0 * y) +
         0.15 * std::sin(13.0 * (x + y) + channel);
}

// Image of the textured fronto-parallel plane Z = plane_depth (reference frame) seen by a
// camera with pose T_cam_ref: every pixel ray is intersected with the plane.
at::Tensor RenderPlane(const PinholeCamera& cam, const Eigen::Isometry3d& T_cam_ref,
                       double plane_depth) {
  const Eigen::Isometry3d T_ref_cam = T_cam_ref.inverse();
  at::Tensor img = at::zeros({1, 3, cam.height(), cam.width()}, at::kDouble);
  auto a = img.accessor<double, 4>();
  for (int v = 0; v < cam.height(); ++v) {
    for (int u = 0; u < cam.width(); ++u) {
      const Eigen::Vector3d dir = T_ref_cam.linear() * cam.Backproject(u, v, 1.0);
      const Eigen::Vector3d o = T_ref_cam.translation();
      const double s = (plane_depth - o.z()) / dir.z();
      const Eigen::Vector3d p = o + s * dir;
      for (int c = 0; c < 3; ++c) a[0][c][v][u] = Texture(p.x(), p.y(), c);
    }
  }
  return img;
}

struct TwoViews {
  PinholeCamera cam{60.0, 60.0, (kW - 1) / 2.0, (kH - 1) / 2.0, kW, kH};
  Eigen::Isometry3d T_src_ref = Eigen::Isometry3d::Identity();
  TwoViews() {
    T_src_ref.linear() = Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitY()).toRotationMatrix();
    T_src_ref.translation() = Eigen::Vector3d(-0.12, 0.02, 0.01);
  }
  at::Tensor K() const { return IntrinsicsTensor(cam, at::kDouble); }
  at::Tensor T() const { return PoseTensor(T_src_ref, at::kDouble); }
};

// Mean absolute photometric error over pixels that see the source image.
double MaskedError(const at::Tensor& a, const at::Tensor& b, const at::Tensor& mask) {
  const at::Tensor m = mask.expand_as(a);
  return ((a - b).abs() * m).sum().item<double>() / std::max(1.0, m.sum().item<double>());
}

TEST(PlaneSweepWarpTest, TrueDepthOfFrontoParallelPlaneGivesNearZeroError) {
  const TwoViews s;
  const double true_depth = 1.5;
  const at::Tensor ref = RenderPlane(s.cam, Eigen::Isometry3d::Identity(), true_depth);
  const at::Tensor src = RenderPlane(s.cam, s.T_src_ref, true_depth);
  const std::vector<double> depths = {1.0, 1.2, 1.35, 1.5, 1.65, 1.8, 2.2, 3.0};
  // A fourth channel of ones tells where the whole bilinear footprint lies inside the source.
  const at::Tensor src4 = at::cat({src, at::ones({1, 1, kH, kW}, at::kDouble)}, 1);
  const at::Tensor warped4 =
      PlaneSweepWarp(src4, s.K(), s.K(), s.T(), DepthsTensor(depths, at::kDouble), kH, kW);
  ASSERT_EQ(warped4.sizes(), (at::IntArrayRef{1, 4, 8, kH, kW}));
  const at::Tensor warped = warped4.slice(1, 0, 3);
  // Compare only where the source sees the reference pixel at every hypothesis.
  const at::Tensor seen =
      (warped4.select(1, 3) > 1 - 1e-9).all(1, true).to(at::kDouble);  // [1,1,H,W]
  ASSERT_GT(seen.mean().item<double>(), 0.5);
  double error_true = 0, error_best_wrong = 1e9;
  for (size_t d = 0; d < depths.size(); ++d) {
    const double e = MaskedError(warped.select(2, d), ref, seen);
    std::printf("depth %.2f m: mean |I_ref - I_warped| = %.5f\n", depths[d], e);
    if (depths[d] == true_depth) {
      error_true = e;
    } else {
      error_best_wrong = std::min(error_best_wrong, e);
    }
  }
  EXPECT_LT(error_true, 0.01);
  EXPECT_GT(error_best_wrong, 5 * error_true);
}

TEST(PlaneSweepWarpTest, AgreesWithExplicitPerPixelProjection) {
  // Warping an image whose channels hold the source pixel coordinates returns, at every
  // reference pixel and depth, the projection of that pixel: bilinear interpolation of a
  // linear function is exact.
  const TwoViews s;
  const at::Tensor u = at::arange(kW, at::kDouble).view({1, kW}).expand({kH, kW});
  const at::Tensor v = at::arange(kH, at::kDouble).view({kH, 1}).expand({kH, kW});
  const at::Tensor coords = at::stack({u, v}, 0).unsqueeze(0);  // [1,2,H,W]
  const std::vector<double> depths = {0.8, 2.0, 5.0};
  const at::Tensor warped =
      PlaneSweepWarp(coords, s.K(), s.K(), s.T(), DepthsTensor(depths, at::kDouble), kH, kW);
  auto w = warped.accessor<double, 5>();
  double max_err = 0;
  int checked = 0;
  for (size_t d = 0; d < depths.size(); ++d) {
    for (int y = 1; y < kH; y += 5) {
      for (int x = 1; x < kW; x += 5) {
        const Eigen::Vector3d p_src = s.T_src_ref * s.cam.Backproject(x, y, depths[d]);
        const Eigen::Vector2d uv = s.cam.Project(p_src);
        if (uv.x() < 1 || uv.y() < 1 || uv.x() > kW - 2 || uv.y() > kH - 2) continue;
        max_err = std::max(
            {max_err, std::abs(w[0][0][d][y][x] - uv.x()), std::abs(w[0][1][d][y][x] - uv.y())});
        ++checked;
      }
    }
  }
  std::printf("homography vs explicit projection: max error %.2e px over %d samples\n", max_err,
              checked);
  EXPECT_GT(checked, 100);
  EXPECT_LT(max_err, 1e-6);
}

TEST(PlaneSweepWarpTest, PerPixelDepthsMatchSharedDepths) {
  const TwoViews s;
  const at::Tensor src = at::rand({2, 4, kH, kW}, at::kDouble);
  const at::Tensor depths = at::tensor({1.0, 1.7, 2.4}, at::kDouble).view({1, 3}).repeat({2, 1});
  const at::Tensor K = s.K().repeat({2, 1, 1}), T = s.T().repeat({2, 1, 1});
  const at::Tensor a = PlaneSweepWarp(src, K, K, T, depths, kH, kW);
  const at::Tensor b =
      PlaneSweepWarp(src, K, K, T, depths.view({2, 3, 1, 1}).expand({2, 3, kH, kW}), kH, kW);
  EXPECT_TRUE(at::allclose(a, b, 1e-12, 1e-12));
}

TEST(PlaneSweepWarpTest, GradientFlowsToSourceFeatures) {
  const TwoViews s;
  const at::Tensor src = at::rand({1, 2, kH, kW}, at::kFloat).requires_grad_(true);
  const at::Tensor out = PlaneSweepWarp(
      src, IntrinsicsTensor(s.cam, at::kFloat), IntrinsicsTensor(s.cam, at::kFloat),
      PoseTensor(s.T_src_ref, at::kFloat), DepthsTensor({1.0, 2.0}, at::kFloat), kH, kW);
  out.sum().backward();
  ASSERT_TRUE(src.grad().defined());
  EXPECT_GT(src.grad().abs().sum().item<double>(), 0.0);
}

TEST(PlaneSweepWarpTest, RejectsBadShapes) {
  const TwoViews s;
  const at::Tensor src = at::rand({1, 2, kH, kW}, at::kDouble);
  EXPECT_THROW(PlaneSweepWarp(src.squeeze(0), s.K(), s.K(), s.T(),
                              DepthsTensor({1.0, 2.0}, at::kDouble), kH, kW),
               c10::Error);
  EXPECT_THROW(PlaneSweepWarp(src, s.K().repeat({2, 1, 1}), s.K(), s.T(),
                              DepthsTensor({1.0, 2.0}, at::kDouble), kH, kW),
               c10::Error);
}

TEST(InverseWarpTest, TrueDepthReconstructsReferenceAndMasksOutside) {
  const TwoViews s;
  const double true_depth = 1.5;
  const at::Tensor ref = RenderPlane(s.cam, Eigen::Isometry3d::Identity(), true_depth);
  const at::Tensor src = RenderPlane(s.cam, s.T_src_ref, true_depth);
  const at::Tensor depth = at::full({1, 1, kH, kW}, true_depth, at::kDouble);
  const InverseWarpResult r = InverseWarp(src, depth, s.K(), s.K(), s.T());
  const double valid = r.in_image.mean().item<double>();
  const double err = MaskedError(r.warped, ref, r.in_image);
  const InverseWarpResult wrong = InverseWarp(src, depth * 0.7, s.K(), s.K(), s.T());
  const double err_wrong = MaskedError(wrong.warped, ref, wrong.in_image);
  std::printf("inverse warp: valid %.3f, error at true depth %.5f, at 0.7x depth %.5f\n", valid,
              err, err_wrong);
  EXPECT_GT(valid, 0.6);
  EXPECT_LT(valid, 1.0);  // the source moved sideways: a band of the reference is not seen
  EXPECT_LT(err, 0.01);
  EXPECT_GT(err_wrong, 5 * err);
  // A depth behind the source camera is never "in the image".
  const Eigen::Isometry3d behind = Eigen::Isometry3d(Eigen::Translation3d(0, 0, -10));
  const InverseWarpResult r_behind =
      InverseWarp(src, depth, s.K(), s.K(), PoseTensor(behind, at::kDouble));
  EXPECT_EQ(r_behind.in_image.sum().item<double>(), 0.0);
  EXPECT_EQ(r_behind.warped.abs().sum().item<double>(), 0.0);
}

TEST(InverseWarpTest, GradientWithRespectToDepthMatchesFiniteDifferences) {
  const TwoViews s;
  const double true_depth = 1.5;
  const at::Tensor src = RenderPlane(s.cam, s.T_src_ref, true_depth);
  const at::Tensor weights = at::rand({1, 3, kH, kW}, at::kDouble);
  // Depth varies per pixel so that each pixel samples a different place (away from the
  // bilinear kinks at integer sample positions, where the derivative is one-sided).
  const at::Tensor base =
      1.2 + 0.5 * at::rand({1, 1, kH, kW}, at::TensorOptions().dtype(at::kDouble));
  auto loss_of = [&](const at::Tensor& d) {
    const InverseWarpResult r = InverseWarp(src, d, s.K(), s.K(), s.T());
    return (r.warped * weights * r.in_image).sum();
  };
  const at::Tensor depth = base.clone().requires_grad_(true);
  loss_of(depth).backward();
  const at::Tensor grad = depth.grad();
  int checked = 0, agree = 0;
  const double h = 1e-7;
  auto g = grad.accessor<double, 4>();
  for (int y = 3; y < kH; y += 7) {
    for (int x = 3; x < kW; x += 7) {
      at::Tensor dp = base.clone(), dm = base.clone();
      dp[0][0][y][x] += h;
      dm[0][0][y][x] -= h;
      const double fd = (loss_of(dp).item<double>() - loss_of(dm).item<double>()) / (2 * h);
      ++checked;
      if (std::abs(fd - g[0][0][y][x]) <= 1e-4 * std::max(1.0, std::abs(fd))) ++agree;
    }
  }
  std::printf("inverse-warp depth gradient: %d of %d pixels agree with finite differences\n", agree,
              checked);
  EXPECT_GE(checked, 40);
  EXPECT_GE(agree, checked * 9 / 10);  // a few may sit on a bilinear kink or the image border
  EXPECT_GT(grad.abs().sum().item<double>(), 0.0);
}

TEST(InverseWarpTest, RunsOnTheDeviceOfItsInputs) {
  if (!at::hasCUDA()) GTEST_SKIP() << "no CUDA device: device placement checked on CPU only";
  const TwoViews s;
  const auto cuda = at::TensorOptions().device(at::kCUDA).dtype(at::kFloat);
  const at::Tensor src = at::rand({1, 3, kH, kW}, cuda);
  const at::Tensor depth = at::full({1, 1, kH, kW}, 1.5, cuda);
  const at::Tensor K = IntrinsicsTensor(s.cam, at::kFloat).to(at::kCUDA);
  const at::Tensor T = PoseTensor(s.T_src_ref, at::kFloat).to(at::kCUDA);
  const InverseWarpResult r = InverseWarp(src, depth, K, K, T);
  EXPECT_TRUE(r.warped.is_cuda());
  EXPECT_TRUE(r.in_image.is_cuda());
}

}  // namespace
}  // namespace adaptive_mvs
