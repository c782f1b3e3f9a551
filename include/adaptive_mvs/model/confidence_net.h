// Confidence-mask network C_tau (docs/TRAINING.md): from the photometric error of one
// warped neighbour and its out-of-image mask, a per-pixel weight in [0, 1].
#pragma once

#include "adaptive_mvs/model/layers.h"

namespace adaptive_mvs {

class ConfidenceNetImpl : public torch::nn::Module {
 public:
  explicit ConfidenceNetImpl(int64_t hidden_channels = 16);
  // |I_ref - I_warped| [B,3,H,W] and C_proj [B,1,H,W] -> C_tau [B,1,H,W] in [0,1]
  torch::Tensor forward(const torch::Tensor& photometric_error, const torch::Tensor& c_proj);

  ConvBnRelu2d conv0{nullptr}, conv1{nullptr}, conv2{nullptr};
  torch::nn::Conv2d mask{nullptr};
};
TORCH_MODULE(ConfidenceNet);

}  // namespace adaptive_mvs
