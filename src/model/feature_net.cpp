#include "adaptive_mvs/model/feature_net.h"

namespace adaptive_mvs {

FeatureNetImpl::FeatureNetImpl() {
  conv0 = register_module("conv0", ConvBnRelu2d(3, 8, 3, 1, 1));
  conv1 = register_module("conv1", ConvBnRelu2d(8, 8, 3, 1, 1));
  conv2 = register_module("conv2", ConvBnRelu2d(8, 16, 5, 2, 2));
  conv3 = register_module("conv3", ConvBnRelu2d(16, 16, 3, 1, 1));
  conv4 = register_module("conv4", ConvBnRelu2d(16, 16, 3, 1, 1));
  conv5 = register_module("conv5", ConvBnRelu2d(16, 32, 5, 2, 2));
  conv6 = register_module("conv6", ConvBnRelu2d(32, 32, 3, 1, 1));
  feature = register_module(
      "feature", torch::nn::Conv2d(torch::nn::Conv2dOptions(32, kChannels, 3).padding(1)));
}

torch::Tensor FeatureNetImpl::forward(const torch::Tensor& images, torch::Tensor* half) {
  TORCH_CHECK(images.dim() == 4 && images.size(1) == 3, "FeatureNet expects [B,3,H,W], got ",
              images.sizes());
  torch::Tensor x = conv1->forward(conv0->forward(images));
  x = conv4->forward(conv3->forward(conv2->forward(x)));
  if (half) *half = x;
  x = conv6->forward(conv5->forward(x));
  return feature->forward(x);
}

}  // namespace adaptive_mvs
