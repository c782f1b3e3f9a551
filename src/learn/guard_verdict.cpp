#include "adaptive_mvs/learn/guard_verdict.h"

namespace adaptive_mvs {

GuardVerdict DecideGuard(const GuardEvidence& e, const OnlineAdapterConfig& c) {
  GuardVerdict v;
  if (!c.guard) {
    v.accept = true;
    return v;
  }
  const bool map_worse = c.map_agreement && std::isfinite(e.map_err_serving) &&
                         e.map_err_candidate > e.map_err_serving + c.map_agreement_tolerance;
  const bool moved_too_much = c.max_moved_fraction > 0 && std::isfinite(e.moved) &&
                              e.moved > c.max_moved_fraction && !(e.gain_t >= c.moved_gain_t);
  const double bar = e.err_serving * (1.0 - c.min_improvement);
  // The initial weights win only when they are the best of the three; a candidate that beats
  // them too is accepted as usual.
  v.revert = std::isfinite(e.err_initial) && e.err_initial < bar &&
             !(std::isfinite(e.err_candidate) && e.err_candidate < e.err_initial);
  // A gain must also be consistent across the held-out pixels (min_gain_t; NaN fails).
  const bool consistent = c.min_gain_t <= 0 || e.gain_t >= c.min_gain_t;
  const bool lower = std::isfinite(e.err_candidate) && e.err_candidate < bar;
  v.accept = !v.revert && lower && consistent && !moved_too_much && !map_worse;
  v.inconsistent = !v.revert && lower && !consistent;
  v.moved_too_much = !v.revert && lower && consistent && moved_too_much;
  v.map_worse = !v.revert && lower && consistent && !moved_too_much && map_worse;
  return v;
}

}  // namespace adaptive_mvs
