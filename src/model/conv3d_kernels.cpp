#include "adaptive_mvs/model/conv3d_kernels.h"

#include <ATen/ATen.h>
#include <ATen/Config.h>
#include <c10/core/GradMode.h>

#include <atomic>

namespace adaptive_mvs {
namespace {

std::atomic<TrainingConvKernels> g_training_kernels{TrainingConvKernels::kOneDnn};

}  // namespace

void SetTrainingConvKernels(TrainingConvKernels kernels) { g_training_kernels = kernels; }

TrainingConvKernels GetTrainingConvKernels() { return g_training_kernels; }

bool OneDnnUsable(const at::Tensor& x) {
  return at::hasMKLDNN() && at::globalContext().userEnabledMkldnn() && x.device().is_cpu() &&
         x.scalar_type() == at::kFloat && x.layout() == at::kStrided;
}

bool UseOneDnnForTraining(const at::Tensor& x) {
  return at::GradMode::is_enabled() && g_training_kernels == TrainingConvKernels::kOneDnn &&
         OneDnnUsable(x);
}

at::Tensor OneDnnConv3d(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias,
                        int64_t stride, int64_t padding) {
  TORCH_CHECK(x.dim() == 5 && weight.dim() == 5, "OneDnnConv3d expects 5-D input and weight");
  // oneDNN wants input and weight in the same layout.
  const at::MemoryFormat format = x.suggest_memory_format();
  const at::Tensor w = weight.suggest_memory_format() == format ? weight : weight.contiguous(format);
  return at::mkldnn_convolution(x.contiguous(format), w,
                                bias.defined() ? c10::optional<at::Tensor>(bias) : c10::nullopt,
                                {padding, padding, padding}, {stride, stride, stride}, {1, 1, 1},
                                1);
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

at::Tensor ParityTransposedConv3d(const at::Tensor& x, const std::vector<at::Tensor>& parity_weights,
                                  const at::Tensor& bias, bool use_onednn) {
  TORCH_CHECK(x.dim() == 5 && parity_weights.size() == 8,
              "ParityTransposedConv3d expects [B,C,D,H,W] and 8 parity weights");
  const int64_t D = x.size(2), H = x.size(3), W = x.size(4);
  const bool onednn = use_onednn && OneDnnUsable(x);
  // An odd output's second tap reads input m + 1: pad one zero at the end of each axis.
  const at::Tensor padded = at::constant_pad_nd(x, {0, 1, 0, 1, 0, 1});
  // Each parity is written into its interleaved positions (differentiable: copy into views).
  at::Tensor y = at::empty({x.size(0), parity_weights[0].size(0), 2 * D, 2 * H, 2 * W},
                           x.options(), x.suggest_memory_format());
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
