// The half-resolution depth refinement: its grid, its zero-initialised start, its confidence,
// its place in the full network, and that it learns to put a depth edge on an image edge.
#include "adaptive_mvs/model/refine_net.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/optim/adam.h>

#include <opencv2/core.hpp>

#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/mvs_net.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

// Random inputs of this suite (test_support.h): sources shifted sideways.
MvsInput RandomInput(int64_t num_views, int64_t H, int64_t W, int64_t D, double d0, double d1) {
  return test::RandomMvsInput(1, num_views, H, W, D, d0, d1, {0.06, 0.01, 0});
}

MvsNetConfig RefinedConfig() {
  MvsNetConfig c;
  c.refine = true;
  return c;
}

TEST(RefineNetTest, UpsamplingPutsHalfGridPixelsOnTheQuarterGrid) {
  const at::Tensor q = at::arange(12, at::kFloat).view({1, 1, 3, 4});  // value 4 y + x
  const at::Tensor h = UpsampleToHalfGrid(q);
  ASSERT_EQ(h.sizes(), (at::IntArrayRef{1, 1, 6, 8}));
  auto value = [&](int64_t y, int64_t x) { return h[0][0][y][x].item<float>(); };
  EXPECT_FLOAT_EQ(value(2, 4), 4 * 1 + 2);    // even pixels are quarter-grid samples
  EXPECT_FLOAT_EQ(value(2, 5), 4 * 1 + 2.5);  // odd ones halfway between two
  EXPECT_FLOAT_EQ(value(3, 5), 4 * 1.5 + 2.5);
  EXPECT_FLOAT_EQ(value(5, 7), 4 * 2 + 3);  // beyond the last sample: repeated
}

TEST(RefineNetTest, AFreshRefinementReturnsTheUpsampledCoarseDepth) {
  at::manual_seed(1);
  RefineNet net;
  net->eval();
  const int64_t B = 2, h = 8, w = 12;
  const at::Tensor depth_values =
      at::stack({at::linspace(0.5, 5.0, 16), at::linspace(2.0, 50.0, 16)});
  const at::Tensor depth = 0.5 + at::rand({B, h, w}) * 4.5;  // inside both ranges' span
  const at::Tensor clamped = at::max(depth, depth_values.select(1, 0).view({B, 1, 1}));
  const at::Tensor conf = at::rand({B, h, w});
  const at::Tensor image = at::rand({B, 3, 2 * h, 2 * w});
  const at::Tensor guide = at::randn({B, 16, 2 * h, 2 * w});
  at::NoGradGuard no_grad;
  const at::Tensor refined = net->forward(clamped, conf, depth_values, image, guide);
  ASSERT_EQ(refined.sizes(), (at::IntArrayRef{B, 2 * h, 2 * w}));
  const at::Tensor expected = UpsampleToHalfGrid(clamped.unsqueeze(1)).squeeze(1);
  EXPECT_LE(((refined - expected).abs() / expected).max().item<double>(), 1e-6);
  EXPECT_THROW(net->forward(clamped, conf, depth_values, image.narrow(2, 0, h), guide), c10::Error);
  EXPECT_THROW(net->forward(clamped, conf, depth_values, image, guide.narrow(1, 0, 8)), c10::Error);

  // A residual moves the depth in normalised inverse depth and stays inside the range.
  net->residual->bias.fill_(0.25);
  const at::Tensor moved = net->forward(clamped, conf, depth_values, image, guide);
  const at::Tensor inv_far = depth_values.select(1, 15).reciprocal().view({B, 1, 1});
  const at::Tensor inv_near = depth_values.select(1, 0).reciprocal().view({B, 1, 1});
  const at::Tensor want =
      at::max(at::min(expected.reciprocal() + 0.25 * (inv_near - inv_far), inv_near), inv_far)
          .reciprocal();
  EXPECT_LE(((moved - want).abs() / want).max().item<double>(), 1e-5);
  EXPECT_GE((moved - depth_values.select(1, 0).view({B, 1, 1})).min().item<float>(), -1e-5f);
  // Nearer, except where the depth was at the near end of the range already.
  EXPECT_LE((moved - expected).max().item<float>(), 1e-6f);
  EXPECT_LT((moved - expected).mean().item<float>(), -0.05f);
}

TEST(RefineNetTest, RefinedConfidenceIsTheMassAroundTheRefinedDepth) {
  // Two coarse pixels side by side: the left one sure of bin 2, the right one of bin 10. The
  // half-grid pixel between them, refined onto either mode, keeps half of that mode's mass; left
  // between the modes (bin 6, a flying pixel) it gets none.
  const int64_t D = 16;
  const at::Tensor depth_values = at::linspace(1.0, 16.0, D).unsqueeze(0);  // bin k at k + 1 m
  at::Tensor prob = at::zeros({1, D, 1, 2});
  prob[0][2][0][0] = 1.0;
  prob[0][10][0][1] = 1.0;
  auto confidence_at = [&](float depth_mid) {
    at::Tensor refined = at::full({1, 2, 4}, 3.0f);
    refined[0][0][1] = depth_mid;
    return RefinedConfidence(prob, depth_values, refined)[0][0][1].item<float>();
  };
  EXPECT_NEAR(confidence_at(3.0f), 0.5f, 1e-6f);   // bin 2 (the left mode)
  EXPECT_NEAR(confidence_at(11.2f), 0.5f, 1e-6f);  // bin 10 (the right mode)
  EXPECT_NEAR(confidence_at(7.0f), 0.0f, 1e-6f);   // between
  // On a coarse pixel's own position with its own depth: its photometric confidence.
  at::Tensor on_left = at::full({1, 2, 4}, 3.0f);
  EXPECT_NEAR(RefinedConfidence(prob, depth_values, on_left)[0][0][0].item<float>(), 1.0f, 1e-6f);
}

// The same distribution of the depth (a Gaussian in inverse depth, 6 % wide) over a wide range
// of hypotheses and over a narrow, scene-fitted one: the 4-bin mass falls with the plane spacing,
// the mass within the relative band does not.
TEST(RefineNetTest, RefinedConfidenceWithinTheRelativeBandDoesNotDependOnThePlaneSpacing) {
  const int64_t D = 64;
  const double depth = 2.0, sigma = 0.06 / depth;  // in inverse depth
  auto confidence = [&](double near, double far, double band) {
    const at::Tensor inv = at::linspace(1.0 / far, 1.0 / near, D, at::kDouble);
    const at::Tensor values = inv.reciprocal().flip(0).to(at::kFloat).unsqueeze(0);  // near first
    const at::Tensor p =
        at::exp(-0.5 * at::pow((values.reciprocal().to(at::kDouble) - 1.0 / depth) / sigma, 2));
    const at::Tensor prob = (p / p.sum()).to(at::kFloat).view({1, D, 1, 1}).expand({1, D, 1, 1});
    const at::Tensor refined = at::full({1, 2, 2}, static_cast<float>(depth));
    return RefinedConfidence(prob.contiguous(), values, refined, band)[0][0][0].item<double>();
  };
  const double wide4 = confidence(0.25, 80, 0), narrow4 = confidence(1.0, 4.5, 0);
  const double wide = confidence(0.25, 80, 0.1), narrow = confidence(1.0, 4.5, 0.1);
  EXPECT_GT(wide4, 0.9);    // 4 bins over 0.25..80 m: +-25 % at 2 m
  EXPECT_LT(narrow4, 0.6);  // 4 bins over 1..4.5 m: +-6 %
  EXPECT_GT(wide, 0.9);
  EXPECT_GT(narrow, 0.85);         // +-10 %: 1.7 sigma each side
  EXPECT_NEAR(wide, wide4, 1e-6);  // the wide bins already span more than the band
  EXPECT_THROW(confidence(1.0, 4.5, -0.1), c10::Error);
}

TEST(RefineNetTest, TheNetworkRefinesAtHalfResolutionAndFreshEqualsTheCoarseDepth) {
  at::manual_seed(2);
  AdaptiveMvsNet net(RefinedConfig());
  net->eval();
  const MvsInput in = RandomInput(3, 64, 96, 16, 1.0, 4.0);
  c10::InferenceMode guard;
  const MvsOutput out = net->forward(in);
  ASSERT_TRUE(out.refined());
  EXPECT_EQ(out.depth.sizes(), (at::IntArrayRef{1, 16, 24}));
  EXPECT_EQ(out.depth_refined.sizes(), (at::IntArrayRef{1, 32, 48}));
  EXPECT_EQ(out.confidence_refined.sizes(), out.depth_refined.sizes());
  EXPECT_FALSE(out.prob_volume.defined());  // kept for the refined confidence only
  EXPECT_EQ(out.finest_stride(), 2);
  EXPECT_TRUE(out.finest_depth().is_same(out.depth_refined));
  EXPECT_TRUE(out.finest_confidence().is_same(out.confidence_refined));
  const at::Tensor up = UpsampleToHalfGrid(out.depth.unsqueeze(1)).squeeze(1);
  EXPECT_LE(((out.depth_refined - up).abs() / up).max().item<double>(), 1e-6);
  EXPECT_GE(out.confidence_refined.min().item<float>(), 0.0f);
  EXPECT_LE(out.confidence_refined.max().item<float>(), 1.0f);
  // Uniform hypotheses: on the coarse pixels the 4-bin confidence of the unchanged depth is the
  // photometric confidence (up to a bin boundary that rounding puts on the other side); the
  // published one also counts the bins within the relative band, so it is never lower.
  ForwardOptions with_volume;
  with_volume.return_prob_volume = true;
  const MvsOutput full = net->forward(in, with_volume);
  const at::Tensor four_bins =
      RefinedConfidence(full.prob_volume, in.depth_values, full.depth_refined, 0.0);
  const at::Tensor on_coarse = four_bins.slice(1, 0, {}, 2).slice(2, 0, {}, 2);
  const double same =
      ((on_coarse - out.photometric_confidence).abs() < 1e-4).to(at::kFloat).mean().item<double>();
  EXPECT_GE(same, 0.97);
  EXPECT_TRUE(at::allclose(full.confidence_refined, out.confidence_refined));
  EXPECT_GE((out.confidence_refined - four_bins).min().item<float>(), -1e-6f);

  // Without the refinement nothing of it exists, and the finest depth is the coarse one.
  AdaptiveMvsNet plain;
  plain->eval();
  const MvsOutput coarse = plain->forward(in);
  EXPECT_FALSE(coarse.refined());
  EXPECT_FALSE(coarse.confidence_refined.defined());
  EXPECT_EQ(coarse.finest_stride(), 4);
  EXPECT_TRUE(coarse.finest_depth().is_same(coarse.depth));
  for (const auto& p : plain->named_parameters()) EXPECT_NE(p.key().rfind("refine.", 0), 0u);
  EXPECT_TRUE(NamedTensors(*net).count("refine.conv1.conv.weight"));
  EXPECT_EQ(NamedTensors(*net).at("refine.conv1.conv.weight").sizes(),
            (at::IntArrayRef{32, 32, 3, 3}));
}

TEST(RefineNetTest, SelfSupervisedGradientsReachTheRefinementOnItsGrid) {
  at::manual_seed(3);
  AdaptiveMvsNet net(RefinedConfig());
  {  // past the zero start, as after the first update
    at::NoGradGuard no_grad;
    net->refine->residual->weight.normal_(0.0, 0.01);
  }
  net->train();
  ForwardOptions options;
  options.synthesize_views = true;
  const MvsOutput out = net->forward(RandomInput(3, 64, 64, 8, 1.0, 3.0), options);
  ASSERT_EQ(out.views_refined.size(), 2u);
  EXPECT_EQ(out.reference_half.sizes(), (at::IntArrayRef{1, 3, 32, 32}));
  for (const auto& v : out.views_refined) {
    EXPECT_EQ(v.warped.sizes(), (at::IntArrayRef{1, 3, 32, 32}));
    ASSERT_TRUE(v.c_tau.defined());
    EXPECT_EQ(v.c_tau.sizes(), (at::IntArrayRef{1, 1, 32, 32}));
  }
  // The refined grid's terms are added to the coarse grid's.
  MvsOutput coarse_only = out;
  coarse_only.views_refined.clear();
  const LossTerms both = SelfSupervisedLoss(out), coarse = SelfSupervisedLoss(coarse_only);
  EXPECT_GT(both.total.item<double>(), coarse.total.item<double>());
  both.total.backward();
  int without = 0;
  for (const auto& p : net->named_parameters()) {
    if (p.key().rfind("refine.", 0) != 0) continue;
    if (!p.value().grad().defined() || p.value().grad().abs().sum().item<double>() == 0) {
      ++without;
      ADD_FAILURE() << "no gradient reaches " << p.key();
    }
  }
  EXPECT_EQ(without, 0);
}

// A vertical depth edge at input column `edge` (a box at `near` before a wall at `far`), on
// the half grid: the true depth, the reference image (the box bright, the wall dark, both
// textured), and the coarse depth a cost volume would give: the quarter grid averaging across
// the edge.
struct EdgeScene {
  at::Tensor gt, image, coarse;
};

EdgeScene MakeEdgeScene(int64_t h, int64_t w, const std::vector<double>& edges, double near,
                        double far) {
  const int64_t B = static_cast<int64_t>(edges.size());
  EdgeScene s;
  s.gt = at::empty({B, 2 * h, 2 * w});
  s.image = at::empty({B, 3, 2 * h, 2 * w});
  const at::Tensor texture = at::rand({B, 3, 2 * h, 2 * w}) * 0.15;
  for (int64_t b = 0; b < B; ++b) {
    const at::Tensor x = at::arange(2 * w, at::kFloat).view({1, 2 * w}).expand({2 * h, 2 * w});
    const at::Tensor box = x < edges[b];
    s.gt[b] = at::where(box, at::full({}, near), at::full({}, far));
    s.image[b] = at::where(box, at::full({}, 0.75f), at::full({}, 0.2f)).unsqueeze(0) + texture[b];
  }
  // The cost volume's depth at quarter-grid pixel j mixes the true depths of the 3 half-grid
  // pixels around it (2j - 1 .. 2j + 1).
  const at::Tensor blurred =
      at::avg_pool2d(s.gt.unsqueeze(1), {3, 3}, {1, 1}, {1, 1}, false, false).squeeze(1);
  s.coarse = blurred.slice(1, 0, {}, 2).slice(2, 0, {}, 2).contiguous();
  return s;
}

TEST(RefineNetTest, LearnsToPutTheDepthEdgeOnTheImageEdge) {
  at::manual_seed(4);
  const int64_t h = 8, w = 16;
  const double near = 1.0, far = 3.0;
  const at::Tensor depth_values = at::linspace(0.5, 4.0, 16).unsqueeze(0);
  RefineNet net;
  net->train();
  torch::optim::Adam optimizer(net->parameters(), torch::optim::AdamOptions(3e-3));
  std::vector<double> edges;
  for (int i = 0; i < 8; ++i) edges.push_back(0);
  for (int step = 0; step < 150; ++step) {
    for (double& e : edges) e = 6 + at::randint(0, 20, {1}).item<double>() + 0.5;
    const EdgeScene s = MakeEdgeScene(h, w, edges, near, far);
    const int64_t B = static_cast<int64_t>(edges.size());
    const at::Tensor refined =
        net->forward(s.coarse, at::ones({B, h, w}), depth_values.repeat({B, 1}), s.image,
                     at::zeros({B, 16, 2 * h, 2 * w}));
    const at::Tensor loss = (refined - s.gt).abs().mean();
    optimizer.zero_grad();
    loss.backward();
    optimizer.step();
  }
  net->eval();
  at::NoGradGuard no_grad;
  // Fresh scenes (new textures), edges after odd and even half-grid pixels.
  const std::vector<double> test_edges = {9.5, 14.5, 19.5, 22.5};
  const EdgeScene s = MakeEdgeScene(h, w, test_edges, near, far);
  const int64_t B = static_cast<int64_t>(test_edges.size());
  const at::Tensor refined =
      net->forward(s.coarse, at::ones({B, h, w}), depth_values.repeat({B, 1}), s.image,
                   at::zeros({B, 16, 2 * h, 2 * w}));
  const at::Tensor bilinear = UpsampleToHalfGrid(s.coarse.unsqueeze(1)).squeeze(1);
  // Errors within 3 half-grid pixels of each edge.
  double err_refined = 0, err_bilinear = 0;
  for (int64_t b = 0; b < B; ++b) {
    const int64_t lo = static_cast<int64_t>(test_edges[b]) - 3, n = 6;
    err_refined +=
        (refined[b].narrow(1, lo, n) - s.gt[b].narrow(1, lo, n)).abs().mean().item<double>();
    err_bilinear +=
        (bilinear[b].narrow(1, lo, n) - s.gt[b].narrow(1, lo, n)).abs().mean().item<double>();
  }
  std::printf(
      "box before a wall, mean |error| within 3 px of the edge: bilinear %.3f m, refined "
      "%.3f m\n",
      err_bilinear / B, err_refined / B);
  EXPECT_LT(err_refined, 0.5 * err_bilinear);
}

TEST(RefineNetTest, CoarseGroundTruthIsValidOnlyOnItsOwnSamples) {
  // MVSNet's DTU depths are 1/4 of the image: on the refinement's 1/2 grid only every other
  // pixel has a ground-truth sample of its own; the others would copy a neighbour's.
  MultiViewSample sample;
  ViewData ref;
  ref.image = cv::Mat(32, 64, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5));
  sample.views.push_back(ref);
  sample.depth_gt = cv::Mat(8, 16, CV_32FC1);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 16; ++x) sample.depth_gt.at<float>(y, x) = 1.0f + x;
  const auto [fine, fine_mask] = GroundTruthOnDepthGrid(sample, 16, 32, torch::kCPU);
  ASSERT_EQ(fine.sizes(), (at::IntArrayRef{1, 16, 32}));
  EXPECT_EQ(fine_mask[0][2][4].item<float>(), 1.0f);
  EXPECT_FLOAT_EQ(fine[0][2][4].item<float>(), 3.0f);  // half-grid pixel 4 = GT pixel 2
  EXPECT_EQ(fine_mask[0][2][5].item<float>(), 0.0f);   // between GT samples
  EXPECT_EQ(fine_mask[0][3][4].item<float>(), 0.0f);
  EXPECT_NEAR(fine_mask.mean().item<double>(), 0.25, 1e-9);
  // On its own grid or a coarser one, every pixel with a depth stays valid (as before).
  const auto [same, same_mask] = GroundTruthOnDepthGrid(sample, 8, 16, torch::kCPU);
  EXPECT_EQ(same_mask.min().item<float>(), 1.0f);
  EXPECT_TRUE(at::equal(same[0][3], at::arange(1, 17, at::kFloat)));
}

}  // namespace
}  // namespace adaptive_mvs
