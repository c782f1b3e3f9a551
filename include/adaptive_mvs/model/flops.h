// Floating-point operation counts of the network (a multiply-add counts as 2), for reporting
// achieved GFLOP/s in benchmarks.
#pragma once

#include <cstdint>

namespace adaptive_mvs {

struct MvsNetFlops {
  double feature = 0;         // FeatureNet over all views
  double cost_volume = 0;     // bilinear warping + variance aggregation
  double regularization = 0;  // CostRegNet
  double total() const { return feature + cost_volume + regularization; }
};

// Forward pass at input size width x height with D hypotheses and `num_sources` sources.
MvsNetFlops CountMvsNetFlops(int64_t width, int64_t height, int64_t num_depths,
                             int64_t num_sources);

}  // namespace adaptive_mvs
