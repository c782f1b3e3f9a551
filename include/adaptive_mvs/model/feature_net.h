// 2D feature extractor of MVSNet (docs/TRAINING.md): 32 channels at 1/4 resolution.
#pragma once

#include "adaptive_mvs/model/layers.h"

namespace adaptive_mvs {

class FeatureNetImpl : public torch::nn::Module {
 public:
  static constexpr int64_t kChannels = 32;
  static constexpr int64_t kStride = 4;
  // The output of conv4: the last stage at half resolution (pixel j on input pixel 2 j), which
  // the depth refinement (model/refine_net.h) takes as guidance.
  static constexpr int64_t kHalfChannels = 16;

  FeatureNetImpl();
  // [B,3,H,W] in [0,1] -> [B,32,H/4,W/4]; with `half`, also *half = [B,16,H/2,W/2] (conv4).
  torch::Tensor forward(const torch::Tensor& images, torch::Tensor* half = nullptr);

  ConvBnRelu2d conv0{nullptr}, conv1{nullptr}, conv2{nullptr}, conv3{nullptr}, conv4{nullptr},
      conv5{nullptr}, conv6{nullptr};
  torch::nn::Conv2d feature{nullptr};
};
TORCH_MODULE(FeatureNet);

}  // namespace adaptive_mvs
