#include "adaptive_mvs/loss/ssim.h"

#include <ATen/ATen.h>

namespace adaptive_mvs {

at::Tensor Ssim(const at::Tensor& x, const at::Tensor& y) {
  TORCH_CHECK(x.dim() == 4 && x.sizes() == y.sizes(), "Ssim expects two [B,C,H,W] tensors of ",
              "equal size, got ", x.sizes(), " and ", y.sizes());
  // Constants for signals in [0, 1]: (0.01 L)^2 and (0.03 L)^2 with L = 1.
  constexpr double kC1 = 0.01 * 0.01, kC2 = 0.03 * 0.03;
  auto pool = [](const at::Tensor& t) {
    return at::avg_pool2d(at::reflection_pad2d(t, {1, 1, 1, 1}), {3, 3}, {1, 1});
  };
  const at::Tensor mu_x = pool(x), mu_y = pool(y);
  const at::Tensor sigma_x = pool(x * x) - mu_x * mu_x;
  const at::Tensor sigma_y = pool(y * y) - mu_y * mu_y;
  const at::Tensor sigma_xy = pool(x * y) - mu_x * mu_y;
  const at::Tensor num = (2 * mu_x * mu_y + kC1) * (2 * sigma_xy + kC2);
  const at::Tensor den = (mu_x * mu_x + mu_y * mu_y + kC1) * (sigma_x + sigma_y + kC2);
  return (num / den).clamp(-1.0, 1.0);
}

}  // namespace adaptive_mvs
