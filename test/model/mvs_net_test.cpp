#include "adaptive_mvs/model/mvs_net.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/nn/module.h>

#include <cmath>

#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

// Random inputs of this suite (test_support.h): sources shifted sideways, depths 1..3 m.
MvsInput RandomInput(int64_t B, int64_t num_views, int64_t H, int64_t W, int64_t D) {
  return test::RandomMvsInput(B, num_views, H, W, D, 1.0, 3.0, {0.05, 0.01, 0});
}

TEST(MvsNetTest, OutputShapesForSeveralSizesAndViewCounts) {
  at::manual_seed(0);
  AdaptiveMvsNet net;
  net->eval();
  struct Case {
    int64_t B, V, H, W, D;
  };
  for (const Case c : {Case{1, 2, 64, 64, 8}, Case{2, 3, 96, 128, 16}, Case{1, 5, 64, 96, 8}}) {
    c10::InferenceMode guard;
    ForwardOptions options;
    options.return_prob_volume = true;
    const MvsOutput out = net->forward(RandomInput(c.B, c.V, c.H, c.W, c.D), options);
    const int64_t h = c.H / 4, w = c.W / 4;
    EXPECT_EQ(out.depth.sizes(), (at::IntArrayRef{c.B, h, w}));
    EXPECT_EQ(out.photometric_confidence.sizes(), (at::IntArrayRef{c.B, h, w}));
    EXPECT_EQ(out.prob_volume.sizes(), (at::IntArrayRef{c.B, c.D, h, w}));
    EXPECT_TRUE(at::allclose(out.prob_volume.sum(1), at::ones({c.B, h, w}), 1e-4, 1e-4));
    EXPECT_GE(out.depth.min().item<float>(), 1.0f - 1e-4f);
    EXPECT_LE(out.depth.max().item<float>(), 3.0f + 1e-4f);
    EXPECT_GE(out.photometric_confidence.min().item<float>(), 0.0f);
    EXPECT_LE(out.photometric_confidence.max().item<float>(), 1.0f);
    EXPECT_TRUE(out.views.empty());
  }
}

TEST(MvsNetTest, RejectsIncompatibleSizesWithAClearMessage) {
  AdaptiveMvsNet net;
  net->eval();
  c10::InferenceMode guard;
  try {
    net->forward(RandomInput(1, 2, 64, 100, 8));
    FAIL() << "width 100 accepted";
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find("multiple of 32"), std::string::npos) << e.what();
  }
  try {
    net->forward(RandomInput(1, 2, 64, 64, 12));
    FAIL() << "D = 12 accepted";
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find("multiple of 8"), std::string::npos) << e.what();
  }
  MvsInput one_view = RandomInput(1, 2, 64, 64, 8);
  one_view.images = one_view.images.narrow(1, 0, 1);
  EXPECT_THROW(net->forward(one_view), c10::Error);
}

TEST(MvsNetTest, LeanInferencePathMatchesAutogradPath) {
  at::manual_seed(1);
  AdaptiveMvsNet net;
  net->eval();
  const MvsInput in = RandomInput(1, 4, 64, 96, 16);
  const MvsOutput with_grad = net->forward(in);
  MvsOutput lean;
  {
    c10::InferenceMode guard;
    lean = net->forward(in);
  }
  EXPECT_TRUE(at::allclose(with_grad.depth.detach(), lean.depth, 1e-5, 1e-5));
  EXPECT_TRUE(
      at::allclose(with_grad.photometric_confidence, lean.photometric_confidence, 1e-5, 1e-5));
}

TEST(MvsNetTest, HalfPrecisionOnCudaMatchesFp32) {
  if (!at::hasCUDA()) GTEST_SKIP() << "no CUDA device: the fp16 path runs on CUDA only";
  at::manual_seed(4);
  AdaptiveMvsNet net;
  net->eval();
  net->to(at::kCUDA);
  MvsInput in = RandomInput(1, 3, 64, 96, 16);
  in.images = in.images.cuda();
  in.intrinsics = in.intrinsics.cuda();
  in.T_world_cam = in.T_world_cam.cuda();
  in.depth_values = in.depth_values.cuda();
  c10::InferenceMode guard;
  const at::Tensor fp32 = net->forward(in).depth;
  net->to(at::kHalf);
  in.images = in.images.to(at::kHalf);
  const at::Tensor fp16 = net->forward(in).depth;
  EXPECT_EQ(fp16.scalar_type(), at::kFloat);  // depth regression promotes to the depths' dtype
  EXPECT_LT((fp16 - fp32).abs().max().item<double>(), 0.05 * 2.0);  // 5 % of the depth range
}

TEST(MvsNetTest, MismatchedPrecisionIsRefusedClearly) {
  AdaptiveMvsNet net;
  net->eval();
  MvsInput in = RandomInput(1, 2, 64, 64, 8);
  in.images = in.images.to(at::kDouble);
  c10::InferenceMode guard;
  try {
    net->forward(in);
    FAIL() << "double images accepted by float weights";
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find("network weights are"), std::string::npos) << e.what();
  }
}

TEST(MvsNetTest, ParameterNamesMirrorTheReferenceStateDict) {
  AdaptiveMvsNet net;
  const auto named = NamedTensors(*net);
  for (const char* name :
       {"feature.conv0.conv.weight", "feature.conv0.bn.running_mean", "feature.conv6.bn.weight",
        "feature.feature.weight", "feature.feature.bias", "cost_regularization.conv0.conv.weight",
        "cost_regularization.conv6.bn.num_batches_tracked", "cost_regularization.conv7.0.weight",
        "cost_regularization.conv7.1.running_var", "cost_regularization.conv9.0.weight",
        "cost_regularization.conv11.1.bias", "cost_regularization.prob.weight",
        "cost_regularization.prob.bias", "confidence.conv0.conv.weight", "confidence.mask.bias"}) {
    EXPECT_TRUE(named.count(name)) << name;
  }
  EXPECT_EQ(named.at("cost_regularization.conv7.0.weight").sizes(),
            (at::IntArrayRef{64, 32, 3, 3, 3}));
  EXPECT_EQ(named.at("feature.conv2.conv.weight").sizes(), (at::IntArrayRef{16, 8, 5, 5}));
  int64_t mvsnet_params = 0;
  for (const auto& p : net->named_parameters()) {
    if (p.key().rfind("confidence.", 0) != 0) mvsnet_params += p.value().numel();
  }
  // FeatureNet + CostRegNet of MVSNet without refinement.
  EXPECT_EQ(mvsnet_params, 338129);  // 40120 (FeatureNet) + 298009 (CostRegNet), by hand
}

TEST(MvsNetTest, LossViewsAreWarpedButNeverMatched) {
  at::manual_seed(5);
  AdaptiveMvsNet net;
  net->eval();
  at::NoGradGuard no_grad;
  MvsInput in = RandomInput(1, 4, 64, 64, 8);
  in.cost_volume_views = 3;  // reference + 2 sources in the cost volume, view 3 a loss view
  ForwardOptions options;
  options.synthesize_views = true;
  const MvsOutput out = net->forward(in, options);
  // The depth is that of the first three views alone ...
  const MvsInput matched = CostVolumeInput(in);
  ASSERT_EQ(matched.images.size(1), 3);
  EXPECT_EQ(matched.cost_volume_views, 0);
  const MvsOutput alone = net->forward(matched, options);
  EXPECT_TRUE(at::allclose(out.depth, alone.depth, 1e-5, 1e-6));
  ASSERT_EQ(alone.views.size(), 2u);
  // ... and another loss view image leaves it unchanged ...
  MvsInput other = in;
  other.images = in.images.clone();
  other.images.select(1, 3).uniform_();
  EXPECT_TRUE(at::allclose(net->forward(other, options).depth, out.depth, 1e-5, 1e-6));
  // ... while only the loss view is warped for the loss, with that depth and its own pose.
  ASSERT_EQ(out.views.size(), 1u);
  ASSERT_TRUE(out.views[0].c_tau.defined());
  MvsInput pair;
  const at::Tensor index = at::tensor(std::vector<int64_t>{0, 3});
  pair.images = in.images.index_select(1, index);
  pair.intrinsics = in.intrinsics.index_select(1, index);
  pair.T_world_cam = in.T_world_cam.index_select(1, index);
  pair.depth_values = in.depth_values;
  at::Tensor reference;
  const auto expected = SynthesizeViews(pair, out.depth, &reference);
  ASSERT_EQ(expected.size(), 1u);
  EXPECT_TRUE(at::allclose(out.views[0].warped, expected[0].warped, 1e-5, 1e-6));
  EXPECT_TRUE(at::equal(out.views[0].c_proj, expected[0].c_proj));
  EXPECT_TRUE(std::isfinite(SelfSupervisedLoss(out).total.item<double>()));
}

TEST(MvsNetTest, SelfSupervisedGradientsReachEveryParameter) {
  at::manual_seed(2);
  AdaptiveMvsNet net;
  net->train();
  ForwardOptions options;
  options.synthesize_views = true;
  const MvsOutput out = net->forward(RandomInput(1, 3, 64, 64, 8), options);
  ASSERT_EQ(out.views.size(), 2u);
  for (const auto& v : out.views) {
    EXPECT_EQ(v.warped.sizes(), (at::IntArrayRef{1, 3, 16, 16}));
    EXPECT_EQ(v.c_proj.sizes(), (at::IntArrayRef{1, 1, 16, 16}));
    ASSERT_TRUE(v.c_tau.defined());
    EXPECT_GE(v.c_tau.min().item<float>(), 0.0f);
    EXPECT_LE(v.c_tau.max().item<float>(), 1.0f);
  }
  const LossTerms loss = SelfSupervisedLoss(out);
  loss.total.backward();
  int without = 0;
  for (const auto& p : net->named_parameters()) {
    const bool ok = p.value().grad().defined() && p.value().grad().abs().sum().item<double>() > 0;
    if (!ok) {
      ++without;
      ADD_FAILURE() << "no gradient reaches " << p.key();
    }
  }
  EXPECT_EQ(without, 0);
}

}  // namespace
}  // namespace adaptive_mvs
