#include "adaptive_mvs/model/flops.h"

namespace adaptive_mvs {
namespace {

// Convolution: 2 * Cin * Cout * kernel volume per output element.
double Conv(double cin, double cout, double kernel_volume, double outputs) {
  return 2.0 * cin * cout * kernel_volume * outputs;
}

}  // namespace

MvsNetFlops CountMvsNetFlops(int64_t width, int64_t height, int64_t num_depths,
                             int64_t num_sources) {
  const double hw = static_cast<double>(width) * height;
  const double views = static_cast<double>(num_sources + 1);
  MvsNetFlops f;
  const double per_view = Conv(3, 8, 9, hw) + Conv(8, 8, 9, hw) + Conv(8, 16, 25, hw / 4) +
                          2 * Conv(16, 16, 9, hw / 4) + Conv(16, 32, 25, hw / 16) +
                          2 * Conv(32, 32, 9, hw / 16);
  f.feature = views * per_view;
  const double n0 = static_cast<double>(num_depths) * (hw / 16);  // volume elements per channel
  // Per source and channel: bilinear sample (~8 flops) and sum / square-sum updates (3);
  // then mean, square and subtraction per channel once (4).
  f.cost_volume = 32 * n0 * (num_sources * 11.0 + 4.0);
  const double n1 = n0 / 8, n2 = n0 / 64, n3 = n0 / 512;
  f.regularization =
      Conv(32, 8, 27, n0) + Conv(8, 16, 27, n1) + Conv(16, 16, 27, n1) + Conv(16, 32, 27, n2) +
      Conv(32, 32, 27, n2) + Conv(32, 64, 27, n3) + Conv(64, 64, 27, n3) +
      // transposed convolutions: every input element scatters Cout x 27 products
      Conv(64, 32, 27, n3) + Conv(32, 16, 27, n2) + Conv(16, 8, 27, n1) + Conv(8, 1, 27, n0);
  return f;
}

}  // namespace adaptive_mvs
