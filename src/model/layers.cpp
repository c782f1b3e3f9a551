#include "adaptive_mvs/model/layers.h"

#include <torch/nn/functional/activation.h>
#include <torch/version.h>

#include "adaptive_mvs/model/conv3d_kernels.h"

namespace adaptive_mvs {

ConvBnRelu2dImpl::ConvBnRelu2dImpl(int64_t in, int64_t out, int64_t kernel, int64_t stride,
                                   int64_t padding, int64_t dilation) {
  conv = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, kernel)
                                                       .stride(stride)
                                                       .padding(padding)
                                                       .dilation(dilation)
                                                       .bias(false)));
  bn = register_module("bn", torch::nn::BatchNorm2d(out));
}

torch::Tensor ConvBnRelu2dImpl::forward(const torch::Tensor& x) {
  return bn->forward(conv->forward(x)).relu_();
}

ConvBnRelu3dImpl::ConvBnRelu3dImpl(int64_t in, int64_t out, int64_t kernel, int64_t stride,
                                   int64_t padding) {
  conv = register_module(
      "conv",
      torch::nn::Conv3d(
          torch::nn::Conv3dOptions(in, out, kernel).stride(stride).padding(padding).bias(false)));
  bn = register_module("bn", torch::nn::BatchNorm3d(out));
}

torch::Tensor ConvBnRelu3dImpl::forward(const torch::Tensor& x, bool onednn) {
  if (onednn &&
      UseOneDnnForTraining(x)) {  // model/conv3d_kernels.h: LibTorch would pick slow_conv3d
    const auto& o = conv->options;
#if TORCH_VERSION_MAJOR > 2 || (TORCH_VERSION_MAJOR == 2 && TORCH_VERSION_MINOR >= 1)
    const int64_t padding = std::get<torch::ExpandingArray<3>>(o.padding())->at(0);  // std::variant
#else
    const int64_t padding = c10::get<torch::ExpandingArray<3>>(o.padding())->at(0);
#endif
    const torch::Tensor y = OneDnnConv3d(x, conv->weight, o.bias() ? conv->bias : torch::Tensor(),
                                         o.stride()->at(0), padding);
    return bn->forward(y).relu_();
  }
  return bn->forward(conv->forward(x)).relu_();
}

}  // namespace adaptive_mvs
