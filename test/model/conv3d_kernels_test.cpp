// The oneDNN 3D convolution kernels (model/conv3d_kernels.h) against LibTorch's own: the same
// outputs and gradients, per layer and for a whole training step of the network.
#include "adaptive_mvs/model/conv3d_kernels.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/autograd.h>

#include <cstdio>

#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"
#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {
namespace {

double MaxDiff(const at::Tensor& a, const at::Tensor& b) {
  return (a - b).abs().max().item<double>();
}

TEST(Conv3dKernelsTest, OneDnnConvolutionEqualsLibTorchsWhereLibTorchWouldNotUseIt) {
  if (!OneDnnUsable(at::zeros({1}))) GTEST_SKIP() << "LibTorch built without oneDNN";
  at::manual_seed(1);
  // 16 x 8 x 12 x 10: below LibTorch's threshold for oneDNN (batch * C * D * H = 1536).
  for (const bool channels_last : {false, true}) {
    for (const int64_t stride : {1, 2}) {
      const auto format =
          channels_last ? at::MemoryFormat::ChannelsLast3d : at::MemoryFormat::Contiguous;
      const at::Tensor x = at::randn({1, 16, 8, 12, 10}).contiguous(format).requires_grad_();
      const at::Tensor w = at::randn({8, 16, 3, 3, 3}).contiguous(format).requires_grad_();
      const at::Tensor b = at::randn({8}).requires_grad_();
      const at::Tensor expected = at::conv3d(x, w, b, {stride, stride, stride}, {1, 1, 1});
      const at::Tensor got = OneDnnConv3d(x, w, b, stride, 1);
      ASSERT_EQ(got.sizes(), expected.sizes());
      EXPECT_LE(MaxDiff(got, expected), 1e-4)
          << "channels_last " << channels_last << " stride " << stride;
      const at::Tensor g = at::randn_like(expected);
      const auto ge = torch::autograd::grad({expected}, {x, w, b}, {g});
      const auto gg = torch::autograd::grad({got}, {x, w, b}, {g});
      for (size_t i = 0; i < 3; ++i) {
        EXPECT_LE(MaxDiff(gg[i], ge[i]), 1e-3 * (1 + ge[i].abs().max().item<double>()))
            << "gradient " << i << ", channels_last " << channels_last << " stride " << stride;
      }
    }
  }
}

TEST(Conv3dKernelsTest, StrideOneBackwardEqualsLibTorchsOnBatchesAndLargeVolumes) {
  if (!OneDnnUsable(at::zeros({1}))) GTEST_SKIP() << "LibTorch built without oneDNN";
  at::manual_seed(2);
  // A batch of two (weight gradient from the per-tap products) and a volume above their size
  // limit (from oneDNN); gradients asked for one input at a time as well.
  for (const auto& shape :
       {std::vector<int64_t>{2, 4, 6, 8, 10}, std::vector<int64_t>{1, 2, 48, 40, 40}}) {
    const at::Tensor x = at::randn(shape).requires_grad_();
    const at::Tensor w = at::randn({3, shape[1], 3, 3, 3}).requires_grad_();
    const at::Tensor b = at::randn({3}).requires_grad_();
    const at::Tensor expected = at::conv3d(x, w, b, {1, 1, 1}, {1, 1, 1});
    const at::Tensor got = OneDnnConv3d(x, w, b, 1, 1);
    EXPECT_LE(MaxDiff(got, expected), 1e-4 * (1 + expected.abs().max().item<double>()));
    const at::Tensor g = at::randn_like(expected);
    const std::vector<at::Tensor> inputs = {x, w, b};
    for (size_t i = 0; i < 3; ++i) {
      const at::Tensor ge = torch::autograd::grad({expected}, {inputs[i]}, {g}, true)[0];
      const at::Tensor gg = torch::autograd::grad({got}, {inputs[i]}, {g}, true)[0];
      ASSERT_TRUE(gg.defined());
      EXPECT_LE(MaxDiff(gg, ge), 1e-4 * (1 + ge.abs().max().item<double>()))
          << "gradient " << i << " at " << x.sizes();
    }
  }
}

TEST(Conv3dKernelsTest, ParityConvolutionsEqualTheTransposedConvolutionAndItsGradients) {
  at::manual_seed(2);
  // Odd, unequal sizes, so that a parity or axis mix-up cannot cancel out.
  const at::Tensor x = at::randn({2, 6, 3, 5, 4}).requires_grad_();
  const at::Tensor w = at::randn({6, 7, 3, 3, 3}).requires_grad_();
  const at::Tensor b = at::randn({7}).requires_grad_();
  const at::Tensor expected = at::conv_transpose3d(x, w, b, {2, 2, 2}, {1, 1, 1}, {1, 1, 1});
  const at::Tensor got = ParityTransposedConv3d(x, ParityWeights(w), b);
  ASSERT_EQ(got.sizes(), expected.sizes());
  EXPECT_EQ(got.sizes(), (at::IntArrayRef{2, 7, 6, 10, 8}));
  const double diff = MaxDiff(got, expected);
  std::printf("parity convolutions: max |difference| %.3g (values up to %.3g)\n", diff,
              expected.abs().max().item<double>());
  EXPECT_LE(diff, 1e-4);
  const at::Tensor g = at::randn_like(expected);
  const auto ge = torch::autograd::grad({expected}, {x, w, b}, {g});
  const auto gg = torch::autograd::grad({got}, {x, w, b}, {g});
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_LE(MaxDiff(gg[i], ge[i]), 1e-3 * (1 + ge[i].abs().max().item<double>()))
        << "gradient " << i;
  }
  EXPECT_THROW(ParityWeights(at::randn({6, 7, 2, 2, 2})), c10::Error);
}

MvsInput SmallInput() {
  const int64_t W = 64, H = 64, V = 3, D = 16;
  const PinholeCamera cam(0.8 * W, 0.8 * W, (W - 1) / 2.0, (H - 1) / 2.0, W, H);
  std::vector<at::Tensor> Ks, Ts;
  for (int64_t v = 0; v < V; ++v) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(0.05 * v, 0.01 * v, 0);
    Ks.push_back(IntrinsicsTensor(cam, at::kFloat).squeeze(0));
    Ts.push_back(PoseTensor(T, at::kFloat).squeeze(0));
  }
  MvsInput in;
  in.images = at::rand({1, V, 3, H, W});
  in.intrinsics = at::stack(Ks).unsqueeze(0);
  in.T_world_cam = at::stack(Ts).unsqueeze(0);
  in.depth_values = at::linspace(1.0, 3.0, D).unsqueeze(0);
  return in;
}

// L_self and every parameter's gradient of one training step with the given kernels: ours
// (oneDNN and the fused cost volume with its own backward) or LibTorch's (its convolutions,
// grid_sampler and autograd through the reference volume).
std::pair<double, std::vector<at::Tensor>> TrainingStep(AdaptiveMvsNet& net, const MvsInput& in,
                                                        bool ours) {
  net->zero_grad();
  ForwardOptions options;
  options.synthesize_views = true;
  options.training_kernels.onednn_3d = ours;
  options.training_kernels.fused_cost_volume = ours;
  const at::Tensor loss = SelfSupervisedLoss(net->forward(in, options)).total;
  loss.backward();
  std::vector<at::Tensor> grads;
  for (const auto& p : net->parameters()) {
    grads.push_back(p.grad().defined() ? p.grad().clone() : at::zeros_like(p));
  }
  return {loss.item<double>(), grads};
}

TEST(Conv3dKernelsTest, ATrainingStepWithOneDnnKernelsEqualsLibTorchs) {
  at::manual_seed(3);
  AdaptiveMvsNet net;
  net->train();
  const MvsInput in = SmallInput();
  // BatchNorm in training mode updates its running statistics: keep them equal for both runs.
  const auto buffers = [&] {
    std::vector<at::Tensor> b;
    for (const auto& t : net->buffers()) b.push_back(t.clone());
    return b;
  };
  const auto restore = [&](const std::vector<at::Tensor>& b) {
    at::NoGradGuard no_grad;
    size_t i = 0;
    for (auto& t : net->buffers()) t.copy_(b[i++]);
  };
  const auto initial = buffers();
  const auto lib = TrainingStep(net, in, /*ours=*/false);
  const auto lib_buffers = buffers();
  restore(initial);
  const auto dnn = TrainingStep(net, in, /*ours=*/true);
  EXPECT_NEAR(dnn.first, lib.first, 1e-4 * std::abs(lib.first));
  ASSERT_EQ(dnn.second.size(), lib.second.size());
  double largest = 0;
  for (const auto& g : lib.second) largest = std::max(largest, g.abs().max().item<double>());
  ASSERT_GT(largest, 0);
  double worst = 0;
  for (size_t i = 0; i < lib.second.size(); ++i) {
    // Relative to the parameter's own gradient, but a gradient that is zero in exact arithmetic
    // (a convolution bias followed by training-mode BatchNorm) is compared with the largest.
    const double scale = std::max(lib.second[i].abs().max().item<double>(), 1e-4 * largest);
    const double rel = MaxDiff(dnn.second[i], lib.second[i]) / scale;
    worst = std::max(worst, rel);
    EXPECT_LE(rel, 1e-3) << "parameter " << i << " (gradient scale " << scale << ")";
  }
  size_t i = 0;
  for (const auto& t : net->buffers()) {
    if (t.is_floating_point()) EXPECT_LE(MaxDiff(t, lib_buffers[i]), 1e-4) << "buffer " << i;
    ++i;
  }
  std::printf(
      "training step: L_self %.6f (oneDNN) vs %.6f (LibTorch), largest gradient "
      "difference %.3g of its parameter's gradient scale\n",
      dnn.first, lib.first, worst);
}

}  // namespace
}  // namespace adaptive_mvs
