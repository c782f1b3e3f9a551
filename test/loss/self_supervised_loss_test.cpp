#include "adaptive_mvs/loss/self_supervised_loss.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/learn/pose_refinement.h"
#include "adaptive_mvs/loss/image_losses.h"
#include "adaptive_mvs/loss/ssim.h"
#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {
namespace {

constexpr int kW = 128, kH = 96;
constexpr double kPlaneDepth = 2.0;

double Texture(double x, double y, int c) {
  return 0.5 + 0.25 * std::sin(3.0 * x + c) * std::cos(2.5 * y) + 0.1 * std::sin(7.0 * (x - y));
}

// Views of a textured fronto-parallel plane at kPlaneDepth in the reference camera.
MvsInput PlaneScene(int num_views) {
  const PinholeCamera cam(100, 100, (kW - 1) / 2.0, (kH - 1) / 2.0, kW, kH);
  std::vector<at::Tensor> images, Ks, Ts;
  for (int v = 0; v < num_views; ++v) {
    Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
    T_world_cam.translation() = Eigen::Vector3d(0.15 * v, -0.05 * v, 0.02 * v);
    at::Tensor img = at::zeros({3, kH, kW}, at::kFloat);
    auto a = img.accessor<float, 3>();
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        const Eigen::Vector3d d = cam.Backproject(x, y, 1.0);
        const Eigen::Vector3d o = T_world_cam.translation();
        const Eigen::Vector3d p = o + (kPlaneDepth - o.z()) / d.z() * d;
        for (int c = 0; c < 3; ++c) a[c][y][x] = static_cast<float>(Texture(p.x(), p.y(), c));
      }
    }
    images.push_back(img);
    Ks.push_back(IntrinsicsTensor(cam, at::kFloat).squeeze(0));
    Ts.push_back(PoseTensor(T_world_cam, at::kFloat).squeeze(0));
  }
  MvsInput in;
  in.images = at::stack(images).unsqueeze(0);
  in.intrinsics = at::stack(Ks).unsqueeze(0);
  in.T_world_cam = at::stack(Ts).unsqueeze(0);
  in.depth_values = at::linspace(1.0, 4.0, 32).unsqueeze(0);
  return in;
}

LossTerms LossAtDepth(const MvsInput& in, double depth) {
  MvsOutput out;
  out.depth = at::full({1, kH / 4, kW / 4}, depth);
  out.views = SynthesizeViews(in, out.depth, &out.reference_small);
  return SelfSupervisedLoss(out);
}

TEST(SelfSupervisedLossTest, NearZeroAtTrueDepthHigherElsewhere) {
  const MvsInput in = PlaneScene(3);
  const LossTerms truth = LossAtDepth(in, kPlaneDepth);
  const LossTerms near = LossAtDepth(in, kPlaneDepth * 0.9);
  const LossTerms far = LossAtDepth(in, kPlaneDepth * 1.5);
  std::printf("L_self at true depth: %s\n", truth.ToString().c_str());
  std::printf("L_self at 0.9x depth: %s\n", near.ToString().c_str());
  std::printf("L_self at 1.5x depth: %s\n", far.ToString().c_str());
  EXPECT_LT(truth.total.item<double>(), 0.05);
  EXPECT_GT(near.total.item<double>(), 4 * truth.total.item<double>());
  EXPECT_GT(far.total.item<double>(), 4 * truth.total.item<double>());
  EXPECT_GT(truth.valid_fraction, 0.5);
  EXPECT_EQ(truth.smoothness, 0.0);  // constant depth
}

TEST(SelfSupervisedLossTest, NonFiniteInputsAreCaught) {
  const MvsInput in = PlaneScene(2);
  MvsOutput out;
  out.depth = at::full({1, kH / 4, kW / 4}, kPlaneDepth);
  out.depth[0][3][4] = std::nanf("");
  out.views = SynthesizeViews(in, out.depth, &out.reference_small);
  try {
    SelfSupervisedLoss(out);
    FAIL() << "NaN depth accepted";
  } catch (const NonFiniteLossError& e) {
    EXPECT_NE(std::string(e.what()).find("predicted depth"), std::string::npos);
  }
}

// The -log(C_tau) regulariser: a constant mask c on every view costs gamma_photo * c * e -
// gamma_mask * log(c) for photometric error e, so lowering the mask pays only where e is large,
// and the mask cannot collapse to 0.
TEST(SelfSupervisedLossTest, MaskRegulariserKeepsMaskWhereConsistent) {
  const MvsInput in = PlaneScene(3);
  auto loss_with_mask = [&](double depth, double c) {
    MvsOutput out;
    out.depth = at::full({1, kH / 4, kW / 4}, depth);
    out.views = SynthesizeViews(in, out.depth, &out.reference_small);
    for (auto& v : out.views) v.c_tau = at::full_like(v.c_proj, c);
    return SelfSupervisedLoss(out);
  };
  const double true_1 = loss_with_mask(kPlaneDepth, 1.0).total.item<double>();
  const double true_half = loss_with_mask(kPlaneDepth, 0.5).total.item<double>();
  EXPECT_LT(true_1, true_half);  // consistent pixels keep their mask at 1
  const LossTerms tiny = loss_with_mask(kPlaneDepth, 1e-3);
  EXPECT_GT(tiny.total.item<double>(), 1.0);  // collapsing the mask is expensive
  EXPECT_NEAR(tiny.mean_confidence, 1e-3, 1e-6);
  EXPECT_NEAR(tiny.mask, 2 * 0.5 * -std::log(1e-3), 1e-3);  // summed over the 2 sources

  SelfSupervisedLossConfig no_reg;
  no_reg.gamma_mask = 0;
  MvsOutput out;
  out.depth = at::full({1, kH / 4, kW / 4}, kPlaneDepth * 1.5);
  out.views = SynthesizeViews(in, out.depth, &out.reference_small);
  for (auto& v : out.views) v.c_tau = at::full_like(v.c_proj, 1e-3);
  EXPECT_LT(SelfSupervisedLoss(out, no_reg).photometric, 1e-2);  // what the regulariser prevents
}

// A second source darker by 30 % (auto-exposure): at the true depth the plain loss pays for
// the exposure, the normalised one does not; it still rises away from the true depth.
TEST(SelfSupervisedLossTest, ExposureNormalisationIgnoresAGainChange) {
  MvsInput in = PlaneScene(3);
  in.images.select(1, 2).mul_(0.7);
  auto loss = [&](double depth, bool normalize) {
    SelfSupervisedLossConfig c;
    c.normalize_exposure = normalize;
    MvsOutput out;
    out.depth = at::full({1, kH / 4, kW / 4}, depth);
    out.views = SynthesizeViews(in, out.depth, &out.reference_small);
    return SelfSupervisedLoss(out, c).photometric;
  };
  const double plain = loss(kPlaneDepth, false), normalised = loss(kPlaneDepth, true);
  EXPECT_GT(plain, 0.3 * 5 * 0.5 * 0.5) << "the darker view's error at the true depth";
  EXPECT_LT(normalised, 0.2 * plain);
  EXPECT_GT(loss(1.4, true), 3 * normalised);
}

// Per-pixel minimum over the sources: a region occluded (replaced) in one source and another in
// the other cost nothing at the true depth with "min", and half their error with "sum".
TEST(SelfSupervisedLossTest, MinimumOverViewsForgivesAnOcclusionSeenByTheOtherView) {
  const MvsInput in = PlaneScene(3);
  auto loss = [&](double depth, const std::string& reduction) {
    MvsOutput out;
    out.depth = at::full({1, kH / 4, kW / 4}, depth);
    out.views = SynthesizeViews(in, out.depth, &out.reference_small);
    // Occluders on the warped grids: the left third of view 1, the right third of view 2.
    const int64_t w = out.reference_small.size(3);
    out.views[0].warped = out.views[0].warped.clone();
    out.views[1].warped = out.views[1].warped.clone();
    out.views[0].warped.narrow(3, 0, w / 3).fill_(0.05);
    out.views[1].warped.narrow(3, w - w / 3, w / 3).fill_(0.95);
    SelfSupervisedLossConfig c;
    c.view_reduction = reduction;
    return SelfSupervisedLoss(out, c);
  };
  const LossTerms s = loss(kPlaneDepth, "sum"), m = loss(kPlaneDepth, "min");
  EXPECT_GT(s.photometric, 0.1);
  // What is left: pixels that only the occluded view sees.
  EXPECT_LT(m.photometric, 0.2 * s.photometric) << m.photometric << " vs " << s.photometric;
  EXPECT_LT(m.ssim, 0.3 * s.ssim) << m.ssim << " vs " << s.ssim;
  EXPECT_GT(loss(1.4, "min").photometric, 2 * m.photometric) << "the true depth stays best";
}

// The per-pixel maps are the loss spread over the pixels: with one source their mean over the
// seen pixels is L_self's photometric + SSIM terms, and the error sits where the depth is wrong.
TEST(SelfSupervisedLossTest, ErrorMapsAverageToTheLossAndShowWhereTheDepthIsWrong) {
  const MvsInput in = PlaneScene(2);
  SelfSupervisedLossConfig c;
  c.gamma_smooth = 0;
  MvsOutput out;
  out.depth = at::full({1, kH / 4, kW / 4}, kPlaneDepth);
  out.depth.narrow(2, 0, kW / 8).fill_(1.3);  // the left half too near
  out.views = SynthesizeViews(in, out.depth, &out.reference_small);
  const LossTerms terms = SelfSupervisedLoss(out, c);
  const std::vector<ReconstructionErrorMap> maps = ReconstructionErrorMaps(out, c);
  ASSERT_EQ(maps.size(), 1u) << "one grid without the refinement";
  const at::Tensor seen = maps[0].seen.to(at::kFloat);
  ASSERT_GT(seen.sum().item<double>(), 0.5 * seen.numel());
  const double mean = ((maps[0].error * seen).sum() / seen.sum()).item<double>();
  EXPECT_NEAR(mean, terms.photometric + terms.ssim, 1e-4 * (terms.photometric + terms.ssim));
  const int64_t w = maps[0].error.size(3);
  // Columns away from the step (SSIM's window mixes a few either side).
  const auto band = [&](int64_t x0, int64_t n) {
    const at::Tensor e = maps[0].error.narrow(3, x0, n), v = seen.narrow(3, x0, n);
    return ((e * v).sum() / v.sum().clamp_min(1)).item<double>();
  };
  EXPECT_GT(band(2, w / 2 - 6), 5 * band(w / 2 + 4, w / 2 - 8))
      << "wrong half " << band(2, w / 2 - 6) << ", right half " << band(w / 2 + 4, w / 2 - 8);
}

// The guard's consistency statistic: the same mean gain is significant when every tile shares
// it and not when it is the small balance of large gains and losses of either sign.
TEST(SelfSupervisedLossTest, PairedTileGainTellsAConsistentGainFromNoise) {
  at::manual_seed(3);
  const auto maps = [](const at::Tensor& error) {
    ReconstructionErrorMap m;
    m.error = error;
    m.seen = at::ones_like(error, at::kBool);
    return std::vector<ReconstructionErrorMap>{m};
  };
  const at::Tensor before = 0.5 + 0.1 * at::rand({2, 1, 32, 40});
  const double gain = 0.002;  // 0.4 % of the error
  // Everywhere a little better (tile means vary by the texture of the error only).
  const at::Tensor uniform = before - gain * (1.0 + 0.2 * at::rand({2, 1, 32, 40}));
  // A random field of +-0.05 per pixel, constant over 8x8 tiles, with the same mean gain.
  const at::Tensor field =
      at::randn({2, 1, 4, 5}).mul(0.05).repeat_interleave(8, 2).repeat_interleave(8, 3);
  const at::Tensor noisy = before - 1.2 * gain - field + field.mean();
  const double t_uniform = PairedTileGain(maps(before), maps(uniform));
  const double t_noisy = PairedTileGain(maps(before), maps(noisy));
  EXPECT_GT(t_uniform, 10.0);
  EXPECT_LT(std::abs(t_noisy), 2.0) << "mean gain " << (before - noisy).mean().item<double>();
  EXPECT_LT(PairedTileGain(maps(uniform), maps(before)), -10.0) << "a loss is negative";
  // Tiles the two do not both see are left out; none left: NaN.
  std::vector<ReconstructionErrorMap> hidden = maps(uniform);
  hidden[0].seen = at::zeros_like(hidden[0].seen);
  EXPECT_TRUE(std::isnan(PairedTileGain(maps(before), hidden)));
  hidden[0].seen.narrow(3, 0, 16).fill_(true);  // 2 tiles across x 4 down x 2 images
  const double t_part = PairedTileGain(maps(before), hidden);
  EXPECT_GT(t_part, 3.0);
  EXPECT_LT(t_part, t_uniform) << "fewer tiles, smaller t";
  EXPECT_THROW(PairedTileGain(maps(before), maps(before.narrow(3, 0, 32))), c10::Error);
}

// A source pose off by 0.6 deg and 1.5 cm: with the true depth held fixed, the photometric
// refinement brings most of the error back and lowers the reconstruction error.
TEST(PoseRefinementTest, RecoversASmallSourcePoseError) {
  const MvsInput truth = PlaneScene(3);
  MvsInput in = truth;
  Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
  delta.linear() = Eigen::AngleAxisd(0.6 * M_PI / 180, Eigen::Vector3d(0.3, 1, 0.2).normalized())
                       .toRotationMatrix();
  delta.translation() = Eigen::Vector3d(0.012, -0.008, 0.004);
  in.T_world_cam = truth.T_world_cam.clone();
  in.T_world_cam[0][1] = at::matmul(truth.T_world_cam[0][1], PoseTensor(delta, at::kFloat)[0]);
  const at::Tensor depth = at::full({1, kH / 4, kW / 4}, kPlaneDepth);
  PoseRefinementConfig c;
  c.iterations = 60;
  const PoseRefinementResult r = RefineSourcePoses(in, depth, c);
  EXPECT_LT(r.final_loss, 0.6 * r.initial_loss) << r.initial_loss << " -> " << r.final_loss;
  const auto err = [&](const at::Tensor& T) {
    return (at::matmul(at::inverse(truth.T_world_cam[0][1]), T[0][1]) - at::eye(4))
        .abs()
        .max()
        .item<double>();
  };
  EXPECT_LT(err(r.input.T_world_cam), 0.5 * err(in.T_world_cam));
  EXPECT_GT(r.max_rotation_deg, 0.1);
  EXPECT_TRUE(at::equal(r.input.T_world_cam[0][0], truth.T_world_cam[0][0]))
      << "the reference stays where it was";
  EXPECT_FALSE(r.input.T_world_cam.requires_grad());
}

TEST(ImageLossesTest, SsimOfIdenticalImagesIsOne) {
  const at::Tensor x = at::rand({2, 3, 16, 20});
  EXPECT_TRUE(at::allclose(Ssim(x, x), at::ones_like(x), 1e-5, 1e-5));
  EXPECT_LT(Ssim(x, at::rand({2, 3, 16, 20})).mean().item<double>(), 0.5);
}

TEST(ImageLossesTest, MaskedLossesNormaliseByValidPixels) {
  const at::Tensor a = at::zeros({1, 3, 4, 4});
  const at::Tensor b = at::ones({1, 3, 4, 4});
  at::Tensor valid = at::zeros({1, 1, 4, 4});
  valid.narrow(3, 0, 2).fill_(1);
  EXPECT_NEAR(MaskedPhotometricL1(a, b, valid, valid).item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(MaskedPhotometricL1(a, b, valid * 0.5, valid).item<double>(), 0.5, 1e-6);
  EXPECT_EQ(MaskedPhotometricL1(a, b, valid * 0, valid * 0).item<double>(), 0.0);
  const at::Tensor d = at::full({1, 4, 4}, 2.0), gt = at::full({1, 4, 4}, 2.5);
  EXPECT_NEAR(SupervisedL1(d, gt, at::ones({1, 4, 4})).item<double>(), 0.5, 1e-6);
}

TEST(ImageLossesTest, SmoothnessIsEdgeAwareAndScaleFree) {
  const at::Tensor ramp = at::linspace(1.0, 2.0, 16).view({1, 1, 1, 16}).expand({1, 1, 8, 16});
  const at::Tensor flat_image = at::full({1, 3, 8, 16}, 0.5);
  const at::Tensor edge_image =
      (at::arange(16).view({1, 1, 1, 16}) % 2).to(at::kFloat).expand({1, 3, 8, 16});
  const double flat = EdgeAwareSmoothness(ramp, flat_image).item<double>();
  const double edges = EdgeAwareSmoothness(ramp, edge_image).item<double>();
  EXPECT_GT(flat, 0.0);
  EXPECT_LT(edges, flat);  // depth steps across image edges cost less
  EXPECT_NEAR(EdgeAwareSmoothness(ramp * 1000.0, flat_image).item<double>(), flat, 1e-6);
}

}  // namespace
}  // namespace adaptive_mvs
