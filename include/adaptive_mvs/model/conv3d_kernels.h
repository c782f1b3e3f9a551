// Which kernels run the 3D convolutions of the cost regularisation.
//
// LibTorch 1.13 sends a CPU convolution to oneDNN only when a heuristic says it pays off; for
// a batch of one 3D volume it requires batch x channels x depth x height > 20480 and otherwise
// runs its own im2col + BLAS kernel (`slow_conv3d`), many times slower on these layers (the
// timings: docs/PERFORMANCE.md, "The two paths"). Transposed 3D convolutions never go to
// oneDNN (`slow_conv_transpose3d`). These helpers call oneDNN directly and write a transposed
// convolution (kernel 3, stride 2, padding 1, output padding 1) as the 8 ordinary convolutions
// of its output parities, which oneDNN runs. Same arithmetic; the results differ from
// LibTorch's kernels by float rounding only (tests: test/model/conv3d_kernels_test.cpp).
#pragma once

#include <ATen/core/Tensor.h>

#include <vector>

namespace adaptive_mvs {

// Whether a training forward pass can send a 3D convolution of x to oneDNN: gradients are
// being recorded and oneDNN can run x. The reference network's modules do so when their
// caller asks (TrainingKernels::onednn_3d, model/mvs_net.h); its eval forward without gradients
// keeps LibTorch's choice, and the fast inference network (model/fused_mvs_net.h) calls oneDNN
// itself.
bool UseOneDnnForTraining(const at::Tensor& x);

// oneDNN can run a convolution on x: a CPU fp32 dense tensor and a LibTorch built with it.
bool OneDnnUsable(const at::Tensor& x);

// 3D convolution through oneDNN (x [B,C,D,H,W], weight [out,in,k,k,k], bias [out] or undefined;
// differentiable). Requires OneDnnUsable(x). While gradients are recorded, a 3x3x3 convolution
// with stride 1 and padding 1 has its own backward: the input gradient as a oneDNN forward
// convolution with the flipped weights, the weight gradient as 27 matrix products on small
// volumes (oneDNN's on large ones), where LibTorch 1.13's oneDNN backward is far slower
// (docs/PERFORMANCE.md).
at::Tensor OneDnnConv3d(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias,
                        int64_t stride, int64_t padding);

// The 8 ordinary convolution weights of a transposed convolution's output parities, from its
// weight [in,out,3,3,3] (differentiable), in the order (d, h, w) = 000, 001, ..., 111. Along
// an axis, output o = 2 i - 1 + k (tap k of input i): even outputs o = 2m take tap 1 of input
// m; odd outputs o = 2m + 1 take tap 2 of input m and tap 0 of input m + 1.
std::vector<at::Tensor> ParityWeights(const at::Tensor& transposed_weight);

// The transposed convolution (kernel 3, stride 2, padding 1, output padding 1) from its parity
// weights: [B,in,D,H,W] -> [B,out,2D,2H,2W]. oneDNN when usable and `use_onednn`, LibTorch's
// conv3d otherwise. Differentiable in x, the weights and the bias.
at::Tensor ParityTransposedConv3d(const at::Tensor& x,
                                  const std::vector<at::Tensor>& parity_weights,
                                  const at::Tensor& bias, bool use_onednn = true);

}  // namespace adaptive_mvs
