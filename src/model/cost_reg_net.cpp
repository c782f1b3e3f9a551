#include "adaptive_mvs/model/cost_reg_net.h"

#include <torch/nn/modules/activation.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/conv.h>

#include "adaptive_mvs/model/conv3d_kernels.h"

namespace adaptive_mvs {
namespace {

torch::nn::Sequential UpBlock(int64_t in, int64_t out) {
  return torch::nn::Sequential(
      torch::nn::ConvTranspose3d(torch::nn::ConvTranspose3dOptions(in, out, 3)
                                     .stride(2)
                                     .padding(1)
                                     .output_padding(1)
                                     .bias(false)),
      torch::nn::BatchNorm3d(out), torch::nn::ReLU(torch::nn::ReLUOptions(true)));
}

// An up-sampling block; while gradients are recorded, its transposed convolution runs as the
// 8 parity convolutions through oneDNN (model/conv3d_kernels.h), on the same parameters.
torch::Tensor Up(torch::nn::Sequential& block, const torch::Tensor& x, bool onednn) {
  if (!(onednn && UseOneDnnForTraining(x))) return block->forward(x);
  auto* conv = block->ptr(0)->as<torch::nn::ConvTranspose3dImpl>();
  auto* bn = block->ptr(1)->as<torch::nn::BatchNorm3dImpl>();
  TORCH_CHECK(conv != nullptr && bn != nullptr, "unexpected up-sampling block layout");
  const torch::Tensor y = ParityTransposedConv3d(
      x, ParityWeights(conv->weight), conv->options.bias() ? conv->bias : torch::Tensor());
  return bn->forward(y).relu_();
}

}  // namespace

CostRegNetImpl::CostRegNetImpl() {
  conv0 = register_module("conv0", ConvBnRelu3d(32, 8));
  conv1 = register_module("conv1", ConvBnRelu3d(8, 16, 3, 2));
  conv2 = register_module("conv2", ConvBnRelu3d(16, 16));
  conv3 = register_module("conv3", ConvBnRelu3d(16, 32, 3, 2));
  conv4 = register_module("conv4", ConvBnRelu3d(32, 32));
  conv5 = register_module("conv5", ConvBnRelu3d(32, 64, 3, 2));
  conv6 = register_module("conv6", ConvBnRelu3d(64, 64));
  conv7 = register_module("conv7", UpBlock(64, 32));
  conv9 = register_module("conv9", UpBlock(32, 16));
  conv11 = register_module("conv11", UpBlock(16, 8));
  prob = register_module("prob", torch::nn::Conv3d(torch::nn::Conv3dOptions(8, 1, 3).padding(1)));
}

torch::Tensor CostRegNetImpl::forward(const torch::Tensor& cost, bool onednn) {
  TORCH_CHECK(cost.dim() == 5 && cost.size(1) == 32, "CostRegNet expects [B,32,D,H,W], got ",
              cost.sizes());
  TORCH_CHECK(cost.size(2) % 8 == 0 && cost.size(3) % 8 == 0 && cost.size(4) % 8 == 0,
              "CostRegNet needs D, H/4 and W/4 divisible by 8, got volume ", cost.sizes(),
              ": use a depth count that is a multiple of 8 and image sizes that are multiples "
              "of 32");
  const torch::Tensor c0 = conv0->forward(cost, onednn);
  const torch::Tensor c2 = conv2->forward(conv1->forward(c0, onednn), onednn);
  const torch::Tensor c4 = conv4->forward(conv3->forward(c2, onednn), onednn);
  torch::Tensor x = conv6->forward(conv5->forward(c4, onednn), onednn);
  x = c4 + Up(conv7, x, onednn);
  x = c2 + Up(conv9, x, onednn);
  x = c0 + Up(conv11, x, onednn);
  if (onednn && UseOneDnnForTraining(x)) return OneDnnConv3d(x, prob->weight, prob->bias, 1, 1);
  return prob->forward(x);
}

}  // namespace adaptive_mvs
