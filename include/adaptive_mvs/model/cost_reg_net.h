// 3D U-Net that regularises the variance cost volume (docs/TRAINING.md).
// D, H and W of its input must be divisible by 8 (three stride-2 levels).
#pragma once

#include <torch/nn/modules/container/sequential.h>

#include "adaptive_mvs/model/layers.h"

namespace adaptive_mvs {

class CostRegNetImpl : public torch::nn::Module {
 public:
  CostRegNetImpl();
  // [B,32,D,H,W] -> [B,1,D,H,W] (unnormalised score per depth). `onednn`: while gradients are
  // recorded, every 3D convolution through oneDNN and the transposed ones as 8 parity
  // convolutions (model/conv3d_kernels.h); false: LibTorch's kernels.
  torch::Tensor forward(const torch::Tensor& cost, bool onednn = true);

  ConvBnRelu3d conv0{nullptr}, conv1{nullptr}, conv2{nullptr}, conv3{nullptr}, conv4{nullptr},
      conv5{nullptr}, conv6{nullptr};
  // ConvTranspose3d (index 0) + BatchNorm3d (index 1) + ReLU: names as MVSNet's state dict.
  torch::nn::Sequential conv7{nullptr}, conv9{nullptr}, conv11{nullptr};
  torch::nn::Conv3d prob{nullptr};
};
TORCH_MODULE(CostRegNet);

}  // namespace adaptive_mvs
