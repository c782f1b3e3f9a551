// Building blocks shared by the networks. Submodule names ("conv", "bn") follow the MVSNet
// reference implementation's state dict so that its weights load name by name.
#pragma once

#include <torch/nn/module.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/pimpl.h>

namespace adaptive_mvs {

// Conv2d (no bias) + BatchNorm2d + ReLU.
class ConvBnRelu2dImpl : public torch::nn::Module {
 public:
  ConvBnRelu2dImpl(int64_t in, int64_t out, int64_t kernel = 3, int64_t stride = 1,
                   int64_t padding = 1, int64_t dilation = 1);
  // [B,in,H,W] -> [B,out,H/stride,W/stride]
  torch::Tensor forward(const torch::Tensor& x);

  torch::nn::Conv2d conv{nullptr};
  torch::nn::BatchNorm2d bn{nullptr};
};
TORCH_MODULE(ConvBnRelu2d);

// Conv3d (no bias) + BatchNorm3d + ReLU.
class ConvBnRelu3dImpl : public torch::nn::Module {
 public:
  ConvBnRelu3dImpl(int64_t in, int64_t out, int64_t kernel = 3, int64_t stride = 1,
                   int64_t padding = 1);
  // [B,in,D,H,W] -> [B,out,D/stride,H/stride,W/stride]. While gradients are recorded and with
  // `onednn`, the convolution runs through oneDNN directly (model/conv3d_kernels.h), on the
  // same parameters.
  torch::Tensor forward(const torch::Tensor& x, bool onednn = true);

  torch::nn::Conv3d conv{nullptr};
  torch::nn::BatchNorm3d bn{nullptr};
};
TORCH_MODULE(ConvBnRelu3d);

}  // namespace adaptive_mvs
