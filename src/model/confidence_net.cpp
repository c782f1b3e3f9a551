#include "adaptive_mvs/model/confidence_net.h"

namespace adaptive_mvs {

ConfidenceNetImpl::ConfidenceNetImpl(int64_t hidden) {
  conv0 = register_module("conv0", ConvBnRelu2d(4, hidden));
  conv1 = register_module("conv1", ConvBnRelu2d(hidden, hidden));
  conv2 = register_module("conv2", ConvBnRelu2d(hidden, hidden));
  mask =
      register_module("mask", torch::nn::Conv2d(torch::nn::Conv2dOptions(hidden, 1, 3).padding(1)));
}

torch::Tensor ConfidenceNetImpl::forward(const torch::Tensor& photometric_error,
                                         const torch::Tensor& c_proj) {
  TORCH_CHECK(photometric_error.dim() == 4 && photometric_error.size(1) == 3,
              "ConfidenceNet expects the photometric error as [B,3,H,W], got ",
              photometric_error.sizes());
  TORCH_CHECK(c_proj.dim() == 4 && c_proj.size(1) == 1 &&
                  c_proj.size(2) == photometric_error.size(2) &&
                  c_proj.size(3) == photometric_error.size(3),
              "ConfidenceNet expects C_proj as [B,1,H,W] matching the error, got ", c_proj.sizes());
  torch::Tensor x = torch::cat({photometric_error, c_proj}, 1);  // [B,4,H,W]
  x = conv2->forward(conv1->forward(conv0->forward(x)));
  return torch::sigmoid(mask->forward(x));  // [B,1,H,W]
}

}  // namespace adaptive_mvs
