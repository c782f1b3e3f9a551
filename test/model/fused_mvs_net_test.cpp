// The fast inference path (fused cost volume, oneDNN 3D kernels, BatchNorm fast_net) against the
// reference network in eval mode: same depth within 1e-4 of the depth range, same confidence;
// and the two cost volumes (model/cost_volume.h) against each other, forward and gradient.
#include "adaptive_mvs/model/fused_mvs_net.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/nn/modules/batchnorm.h>

#include <filesystem>

#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/cost_volume.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

// Random inputs of this suite (test_support.h): sources shifted sideways, up and forward.
MvsInput RandomInput(int64_t num_views, int64_t H, int64_t W, int64_t D, double d0, double d1) {
  return test::RandomMvsInput(1, num_views, H, W, D, d0, d1, {0.08, 0.015, 0.01});
}

// BatchNorm statistics and affine parameters far from their initial 0 / 1, so that folding
// them wrongly shows.
void RandomizeBatchNorm(torch::nn::Module& model) {
  at::NoGradGuard no_grad;
  for (const auto& m : model.modules(/*include_self=*/false)) {
    torch::Tensor mean, var, weight, bias;
    if (auto* bn = m->as<torch::nn::BatchNorm2dImpl>()) {
      mean = bn->running_mean, var = bn->running_var, weight = bn->weight, bias = bn->bias;
    } else if (auto* bn3 = m->as<torch::nn::BatchNorm3dImpl>()) {
      mean = bn3->running_mean, var = bn3->running_var, weight = bn3->weight, bias = bn3->bias;
    } else {
      continue;
    }
    mean.copy_(at::randn_like(mean) * 0.3);
    var.copy_(at::rand_like(var) * 2.0 + 0.2);
    weight.copy_(at::rand_like(weight) + 0.5);
    bias.copy_(at::randn_like(bias) * 0.2);
  }
}

struct Difference {
  double depth = 0, confidence = 0;
};

Difference Compare(AdaptiveMvsNet& net, const MvsInput& in, FusedMvsNetVariant variant = {}) {
  net->eval();
  MvsOutput ref;
  {
    c10::InferenceMode guard;
    ref = net->forward(in);
  }
  const FusedMvsNet fast_net(*net, variant);
  const MvsOutput fast = fast_net.forward(in);
  EXPECT_EQ(fast.depth.sizes(), ref.depth.sizes());
  Difference d;
  d.depth = (fast.depth - ref.depth).abs().max().item<double>();
  d.confidence =
      (fast.photometric_confidence - ref.photometric_confidence).abs().max().item<double>();
  return d;
}

TEST(FusedMvsNetTest, MatchesTheReferenceWithRandomBatchNorm) {
  at::manual_seed(3);
  AdaptiveMvsNet net;
  RandomizeBatchNorm(*net);
  const double d0 = 0.5, d1 = 10.0;
  const Difference d = Compare(net, RandomInput(3, 128, 160, 48, d0, d1));
  std::printf(
      "random weights: max |depth difference| %.3g m (%.3g of the range), confidence %.3g\n",
      d.depth, d.depth / (d1 - d0), d.confidence);
  EXPECT_LE(d.depth, 1e-4 * (d1 - d0));
  EXPECT_LE(d.confidence, 1e-3);
}

TEST(FusedMvsNetTest, MatchesTheReferenceWithTheDefaultWeights) {
  const std::filesystem::path model =
      std::filesystem::path(AMVS_SOURCE_DIR) / "models" / "adaptive_mvs_default.pt";
  ASSERT_TRUE(std::filesystem::exists(model)) << model;
  AdaptiveMvsNet net = LoadCheckpoint(model.string(), torch::kCPU);
  at::manual_seed(4);
  const double d0 = 0.3, d1 = 20.0;
  const MvsInput in = RandomInput(5, 128, 160, 64, d0, d1);
  for (const bool split : {false, true}) {
    FusedMvsNetVariant variant;
    variant.split_transposed = split;
    variant.onednn_3d = split;  // both off, both on
    const Difference d = Compare(net, in, variant);
    std::printf(
        "default weights, split transposed + oneDNN %d: max |depth difference| %.3g m "
        "(%.3g of the range), confidence %.3g\n",
        split, d.depth, d.depth / (d1 - d0), d.confidence);
    EXPECT_LE(d.depth, 1e-4 * (d1 - d0));
    EXPECT_LE(d.confidence, 1e-3);
  }
  // The cost volume and first layer in slices of hypotheses: none, automatic (the default), a
  // ragged last slice (64 = 12 x 5 + 4), and single hypotheses.
  for (const int64_t chunk : {0, -1, 5, 1}) {
    FusedMvsNetVariant variant;
    variant.depth_chunk = chunk;
    const Difference d = Compare(net, in, variant);
    std::printf(
        "default weights, depth chunk %ld: max |depth difference| %.3g m (%.3g of the "
        "range), confidence %.3g\n",
        static_cast<long>(chunk), d.depth, d.depth / (d1 - d0), d.confidence);
    EXPECT_LE(d.depth, 1e-4 * (d1 - d0));
    EXPECT_LE(d.confidence, 1e-3);
  }
}

TEST(FusedMvsNetTest, RefinementMatchesTheReference) {
  at::manual_seed(9);
  MvsNetConfig config;
  config.refine = true;
  AdaptiveMvsNet net(config);
  RandomizeBatchNorm(*net);  // the refinement's BatchNorm too
  {  // a trained-looking residual layer: the zero start would hide a wrong refinement
    at::NoGradGuard no_grad;
    net->refine->residual->weight.normal_(0.0, 0.05);
    net->refine->residual->bias.fill_(0.02);
  }
  net->eval();
  const double d0 = 0.5, d1 = 6.0;
  const MvsInput in = RandomInput(4, 64, 96, 16, d0, d1);
  MvsOutput ref;
  {
    c10::InferenceMode guard;
    ref = net->forward(in);
  }
  ASSERT_TRUE(ref.refined());
  const at::Tensor up = UpsampleToHalfGrid(ref.depth.unsqueeze(1)).squeeze(1);
  EXPECT_GT((ref.depth_refined - up).abs().max().item<double>(), 0.01);  // it does refine
  // Slices and whole volume, fused or reference cost volume: the guide features are taken from
  // each path's own feature pass.
  for (const int64_t chunk : {-1, 0}) {
    for (const bool fused : {true, false}) {
      FusedMvsNetVariant variant;
      variant.depth_chunk = chunk;
      variant.fused_cost_volume = fused;
      const FusedMvsNet fast_net(*net, variant);
      ASSERT_TRUE(fast_net.refines());
      FusedMvsNetProfile profile;
      const MvsOutput fast = fast_net.forward(in, &profile);
      ASSERT_TRUE(fast.refined());
      ASSERT_EQ(fast.depth_refined.sizes(), ref.depth_refined.sizes());
      const double dd = (fast.depth_refined - ref.depth_refined).abs().max().item<double>();
      const double dc =
          (fast.confidence_refined - ref.confidence_refined).abs().max().item<double>();
      // A bin boundary may fall either side of a refined depth in the two paths' rounding: the
      // confidence may then differ at a few pixels.
      const double same_conf = ((fast.confidence_refined - ref.confidence_refined).abs() < 1e-3)
                                   .to(at::kFloat)
                                   .mean()
                                   .item<double>();
      std::printf(
          "refined, depth chunk %ld, fused %d: max |refined depth difference| %.3g of "
          "the range, confidence %.3g (%.4f within 1e-3), refinement %.4f s\n",
          static_cast<long>(chunk), fused, dd / (d1 - d0), dc, same_conf, profile.refinement_s);
      EXPECT_LE(dd, 1e-4 * (d1 - d0));
      EXPECT_GE(same_conf, 0.999);
      EXPECT_LE((fast.depth - ref.depth).abs().max().item<double>(), 1e-4 * (d1 - d0));
      EXPECT_GT(profile.refinement_s, 0.0);
    }
  }
  // Without it on request: the coarse depth only, as a model without the refinement.
  FusedMvsNetVariant coarse_only;
  coarse_only.refine = false;
  const FusedMvsNet fast_net(*net, coarse_only);
  EXPECT_FALSE(fast_net.refines());
  const MvsOutput fast = fast_net.forward(in);
  EXPECT_FALSE(fast.refined());
  EXPECT_LE((fast.depth - ref.depth).abs().max().item<double>(), 1e-4 * (d1 - d0));
}

TEST(FusedMvsNetTest, SplitTransposedEqualsTheTransposedConvolution) {
  at::manual_seed(5);
  // Odd and unequal sizes, so that a parity or axis mix-up cannot cancel out.
  const at::Tensor x = at::randn({2, 6, 3, 5, 4});
  for (const bool channels_last : {false, true}) {
    FoldedConv conv;
    conv.transposed = true;
    conv.dims = 3;
    conv.stride = 2;
    conv.padding = 1;
    conv.relu = false;
    conv.weight = at::randn({6, 7, 3, 3, 3});  // [in, out, k, k, k]
    conv.bias = at::randn({7});
    at::Tensor in = x;
    if (channels_last) {
      conv.weight = conv.weight.contiguous(at::MemoryFormat::ChannelsLast3d);
      in = x.contiguous(at::MemoryFormat::ChannelsLast3d);
    }
    const at::Tensor expected = conv(in);
    SplitTransposed(conv);
    ASSERT_EQ(conv.parity_weights.size(), 8u);
    for (const bool onednn : {false, true}) {
      conv.onednn = onednn;
      const at::Tensor got = conv(in);
      ASSERT_EQ(got.sizes(), expected.sizes());
      EXPECT_EQ(got.sizes(), (std::vector<int64_t>{2, 7, 6, 10, 8}));
      const double diff = (got - expected).abs().max().item<double>();
      std::printf("channels_last %d, oneDNN %d: max |difference| %.3g (values up to %.3g)\n",
                  channels_last, onednn, diff, expected.abs().max().item<double>());
      EXPECT_LE(diff, 1e-4);
    }
  }
  FoldedConv plain;
  plain.weight = at::randn({7, 6, 3, 3, 3});
  plain.dims = 3;
  EXPECT_THROW(SplitTransposed(plain), c10::Error);
}

TEST(FusedMvsNetTest, IsASnapshotThatFoldsAgainAfterTheWeightsChange) {
  at::manual_seed(5);
  AdaptiveMvsNet net;
  RandomizeBatchNorm(*net);
  net->eval();
  const MvsInput in = RandomInput(3, 64, 96, 16, 1.0, 4.0);
  const FusedMvsNet before(*net);
  {
    at::NoGradGuard no_grad;
    for (auto& p : net->cost_regularization->parameters()) p.add_(at::randn_like(p) * 0.05);
  }
  const FusedMvsNet after(*net);
  MvsOutput ref;
  {
    c10::InferenceMode guard;
    ref = net->forward(in);
  }
  const double stale = (before.forward(in).depth - ref.depth).abs().max().item<double>();
  const double fresh = (after.forward(in).depth - ref.depth).abs().max().item<double>();
  EXPECT_GT(stale, 1e-3);
  EXPECT_LE(fresh, 1e-4 * 3.0);
}

TEST(FusedMvsNetTest, FusedCostVolumeEqualsTheReferenceVolume) {
  at::manual_seed(6);
  AdaptiveMvsNet net;
  net->eval();
  MvsInput in = RandomInput(4, 64, 96, 16, 0.5, 6.0);
  // Source 3 turned by 70 degrees and moved forward: many hypotheses fall outside its image or
  // behind it, which both paths must treat as zero padding.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(70.0 * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.3, 0.0, 1.5);
  in.T_world_cam.select(1, 3).copy_(PoseTensor(T, at::kFloat).squeeze(0));
  c10::InferenceMode guard;
  const FeatureFunction features = [&](const torch::Tensor& x) { return net->feature->forward(x); };
  const torch::Tensor ref = VarianceCostVolume(in, features);
  const torch::Tensor fused = FusedVarianceCostVolume(in, features);
  ASSERT_EQ(fused.sizes(), ref.sizes());
  const double scale = ref.abs().max().item<double>();
  const double diff = (fused - ref).abs().max().item<double>();
  std::printf("fused cost volume: max |difference| %.3g (volume max %.3g)\n", diff, scale);
  EXPECT_GT(scale, 0.0);
  EXPECT_LE(diff, 1e-4 * scale);
}

TEST(FusedMvsNetTest, FusedCostVolumeGradientEqualsTheReferenceGradient) {
  // The fused volume's own backward against autograd through grid_sampler and the reference
  // volume: the gradients of a random linear function of the volume with respect to the
  // feature weights and to every view's image, with a source partly behind and outside; with
  // the network's 32 channels (the vectorised kernels) and with 6 (the generic ones).
  for (const int64_t channels : {32, 6}) {
    at::manual_seed(8);
    MvsInput in = RandomInput(3, 64, 96, 16, 0.5, 6.0);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() =
        Eigen::AngleAxisd(60.0 * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.3, 0.0, 1.2);
    in.T_world_cam.select(1, 2).copy_(PoseTensor(T, at::kFloat).squeeze(0));
    in.images.requires_grad_(true);
    const at::Tensor weight = (at::randn({channels, 3, 4, 4}) * 0.3).requires_grad_(true);
    const FeatureFunction features = [&](const torch::Tensor& x) {
      return at::conv2d(x, weight, {}, 4).tanh();  // stride 4, as the feature network
    };
    const at::Tensor probe = at::randn({1, channels, 16, 16, 24});
    const auto gradients = [&](bool fused) {
      const at::Tensor volume =
          fused ? FusedVarianceCostVolume(in, features) : VarianceCostVolume(in, features);
      EXPECT_EQ(volume.sizes(), probe.sizes());
      const auto g = torch::autograd::grad({(volume * probe).sum()}, {weight, in.images});
      return std::make_pair(volume.detach(), g);
    };
    const auto ref = gradients(false);
    const auto fused = gradients(true);
    EXPECT_LE((fused.first - ref.first).abs().max().item<double>(),
              1e-4 * ref.first.abs().max().item<double>());
    for (size_t i = 0; i < 2; ++i) {
      const double scale = ref.second[i].abs().max().item<double>();
      const double diff = (fused.second[i] - ref.second[i]).abs().max().item<double>();
      std::printf("%lld channels, gradient %zu: max |difference| %.3g of scale %.3g\n",
                  static_cast<long long>(channels), i, diff, scale);
      EXPECT_GT(scale, 0.0);
      EXPECT_LE(diff, 1e-3 * scale)
          << (i == 0 ? "feature weights" : "images") << ", " << channels << " channels";
    }
    // Every view got gradient, the source partly out of view too.
    for (int64_t v = 0; v < 3; ++v) {
      EXPECT_GT(fused.second[1].select(1, v).abs().sum().item<double>(), 0.0) << "view " << v;
    }
  }
}

}  // namespace
}  // namespace adaptive_mvs
