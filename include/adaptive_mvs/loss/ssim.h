// Structural similarity with a 3x3 window (reflection-padded, so the map keeps its size).
#pragma once

#include <ATen/core/Tensor.h>

namespace adaptive_mvs {

// [B,C,H,W] x [B,C,H,W] -> SSIM map [B,C,H,W] in [-1, 1] (1 = identical).
at::Tensor Ssim(const at::Tensor& x, const at::Tensor& y);

}  // namespace adaptive_mvs
