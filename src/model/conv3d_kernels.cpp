#include "adaptive_mvs/model/conv3d_kernels.h"

#include <ATen/ATen.h>
#include <ATen/Config.h>
#include <c10/core/GradMode.h>
#include <torch/csrc/autograd/custom_function.h>

#include <array>

namespace adaptive_mvs {
bool OneDnnUsable(const at::Tensor& x) {
  return at::hasMKLDNN() && at::globalContext().userEnabledMkldnn() && x.device().is_cpu() &&
         x.scalar_type() == at::kFloat && x.layout() == at::kStrided;
}

bool UseOneDnnForTraining(const at::Tensor& x) {
  return at::GradMode::is_enabled() && OneDnnUsable(x);
}

namespace {

at::Tensor OneDnnForward(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias,
                         int64_t stride, int64_t padding) {
  // oneDNN wants input and weight in the same layout.
  const at::MemoryFormat format = x.suggest_memory_format();
  const at::Tensor w =
      weight.suggest_memory_format() == format ? weight : weight.contiguous(format);
  return at::mkldnn_convolution(
      x.contiguous(format), w, bias.defined() ? c10::optional<at::Tensor>(bias) : c10::nullopt,
      {padding, padding, padding}, {stride, stride, stride}, {1, 1, 1}, 1);
}

// Volumes of at most this many voxels get their weight gradient from 27 matrix products (one
// per tap); larger ones from oneDNN, which is faster there (the measurements behind the
// threshold: docs/PERFORMANCE.md, "Stride-1 3x3x3 convolutions have their own backward").
constexpr int64_t kTapProductsMaxVoxels = 65536;

// The weight gradient of a 3x3x3, stride 1, padding 1 convolution:
// dW[o, i, k] = sum over batch and voxels p of dY[o, p] X[i, p + k - 1].
at::Tensor WeightGradient(const at::Tensor& x, const at::Tensor& grad_y, const at::Tensor& weight) {
  const int64_t B = x.size(0), in = x.size(1), D = x.size(2), H = x.size(3), W = x.size(4);
  const int64_t out = grad_y.size(1), voxels = D * H * W;
  if (voxels > kTapProductsMaxVoxels) {
    return std::get<1>(at::convolution_backward(grad_y, x, weight, c10::nullopt, {1, 1, 1},
                                                {1, 1, 1}, {1, 1, 1}, false, {0, 0, 0}, 1,
                                                {false, true, false}));
  }
  const at::Tensor padded = at::constant_pad_nd(x, {1, 1, 1, 1, 1, 1});
  const at::Tensor dy = grad_y.reshape({B, out, voxels});
  at::Tensor grad_w = at::empty({out, in, 3, 3, 3}, weight.options());
  for (int64_t a = 0; a < 3; ++a) {
    for (int64_t b = 0; b < 3; ++b) {
      for (int64_t c = 0; c < 3; ++c) {
        const at::Tensor shifted = padded.slice(2, a, a + D)
                                       .slice(3, b, b + H)
                                       .slice(4, c, c + W)
                                       .reshape({B, in, voxels});
        grad_w.select(4, c).select(3, b).select(2, a).copy_(
            at::matmul(dy, shifted.transpose(1, 2)).sum(0));
      }
    }
  }
  return grad_w;
}

// A 3x3x3 convolution with stride 1 and padding 1 through oneDNN, with its own backward:
// LibTorch 1.13's oneDNN backward is many times slower than a forward convolution of the same
// size (docs/PERFORMANCE.md). The input gradient of such a
// convolution is the convolution of the output gradient with the weights flipped in space and
// with input and output channels swapped.
class StrideOneConv3d : public torch::autograd::Function<StrideOneConv3d> {
 public:
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& x,
                            const at::Tensor& weight, const c10::optional<at::Tensor>& bias) {
    ctx->save_for_backward({x, weight});
    ctx->saved_data["bias"] = bias.has_value();
    return OneDnnForward(x, weight, bias.value_or(at::Tensor()), 1, 1);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const at::Tensor& x = saved[0];
    const at::Tensor& weight = saved[1];
    const at::Tensor grad_y = grads[0].contiguous();
    at::Tensor grad_x, grad_w, grad_b;
    if (ctx->needs_input_grad(0)) {
      grad_x = OneDnnForward(grad_y, weight.flip({2, 3, 4}).transpose(0, 1).contiguous(),
                             at::Tensor(), 1, 1);
    }
    if (ctx->needs_input_grad(1)) grad_w = WeightGradient(x.contiguous(), grad_y, weight);
    if (ctx->saved_data["bias"].toBool() && ctx->needs_input_grad(2)) {
      grad_b = grad_y.sum({0, 2, 3, 4});
    }
    return {grad_x, grad_w, grad_b};
  }
};

}  // namespace

at::Tensor OneDnnConv3d(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias,
                        int64_t stride, int64_t padding) {
  TORCH_CHECK(x.dim() == 5 && weight.dim() == 5, "OneDnnConv3d expects 5-D input and weight");
  if (at::GradMode::is_enabled() && stride == 1 && padding == 1 && weight.size(2) == 3 &&
      weight.size(3) == 3 && weight.size(4) == 3 &&
      (x.requires_grad() || weight.requires_grad() || (bias.defined() && bias.requires_grad()))) {
    // An absent bias as nullopt: autograd cannot record an undefined tensor as an input.
    return StrideOneConv3d::apply(x, weight,
                                  bias.defined() ? c10::optional<at::Tensor>(bias) : c10::nullopt);
  }
  return OneDnnForward(x, weight, bias, stride, padding);
}

std::vector<at::Tensor> ParityWeights(const at::Tensor& transposed_weight) {
  const at::Tensor& t = transposed_weight;
  TORCH_CHECK(t.dim() == 5 && t.size(2) == 3 && t.size(3) == 3 && t.size(4) == 3,
              "ParityWeights expects a [in,out,3,3,3] transposed-convolution weight, got ",
              t.sizes());
  const at::Tensor w = t.transpose(0, 1);  // [out, in, 3, 3, 3]
  const at::Tensor even = at::tensor({1}, at::kLong), odd = at::tensor({2, 0}, at::kLong);
  std::vector<at::Tensor> parts;
  for (int pd = 0; pd < 2; ++pd) {
    const at::Tensor wd = w.index_select(2, pd ? odd : even);
    for (int ph = 0; ph < 2; ++ph) {
      const at::Tensor wh = wd.index_select(3, ph ? odd : even);
      for (int pw = 0; pw < 2; ++pw) {
        parts.push_back(wh.index_select(4, pw ? odd : even).contiguous(t.suggest_memory_format()));
      }
    }
  }
  return parts;
}

at::Tensor ParityTransposedConv3d(const at::Tensor& x,
                                  const std::vector<at::Tensor>& parity_weights,
                                  const at::Tensor& bias, bool use_onednn) {
  TORCH_CHECK(x.dim() == 5 && parity_weights.size() == 8,
              "ParityTransposedConv3d expects [B,C,D,H,W] and 8 parity weights");
  const int64_t D = x.size(2), H = x.size(3), W = x.size(4);
  const bool onednn = use_onednn && OneDnnUsable(x);
  // An odd output's second tap reads input m + 1: pad one zero at the end of each axis.
  const at::Tensor padded = at::constant_pad_nd(x, {0, 1, 0, 1, 0, 1});
  // Each parity is written into its interleaved positions (differentiable: copy into views).
  at::Tensor y = at::empty({x.size(0), parity_weights[0].size(0), 2 * D, 2 * H, 2 * W}, x.options(),
                           x.suggest_memory_format());
  int index = 0;
  for (int64_t pd = 0; pd < 2; ++pd) {
    for (int64_t ph = 0; ph < 2; ++ph) {
      for (int64_t pw = 0; pw < 2; ++pw) {
        const at::Tensor in = padded.slice(2, 0, D + pd).slice(3, 0, H + ph).slice(4, 0, W + pw);
        const at::Tensor& w = parity_weights[index++];
        const at::Tensor part = onednn ? OneDnnConv3d(in, w, bias, 1, 0) : at::conv3d(in, w, bias);
        y.slice(2, pd, 2 * D, 2).slice(3, ph, 2 * H, 2).slice(4, pw, 2 * W, 2).copy_(part);
      }
    }
  }
  return y;
}

}  // namespace adaptive_mvs
