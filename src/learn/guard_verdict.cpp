#include "adaptive_mvs/learn/guard_verdict.h"

namespace adaptive_mvs {

namespace {

// The moved-depth test (max_moved_fraction): too much confident depth moved for the gain t.
bool MovedTooMuch(const GuardEvidence& e, const OnlineAdapterConfig& c, double gain_t) {
  return c.max_moved_fraction > 0 && std::isfinite(e.moved) && e.moved > c.max_moved_fraction &&
         !(gain_t >= c.moved_gain_t);
}

// The map judge: lower error against the held-out targets, a consistent gain, the photometric
// error within its tolerance, and no more moved depth than the moved test allows.
bool MapTestPasses(const GuardEvidence& e, const OnlineAdapterConfig& c) {
  if (!std::isfinite(e.map_err_serving) || !std::isfinite(e.map_err_candidate)) return false;
  const bool lower = e.map_err_candidate < e.map_err_serving * (1.0 - c.min_improvement);
  const bool consistent = c.min_gain_t <= 0 || e.map_gain_t >= c.min_gain_t;
  const bool photometric = std::isfinite(e.err_candidate) && std::isfinite(e.err_serving) &&
                           e.err_candidate <= e.err_serving * (1.0 + c.map_photometric_tolerance);
  return lower && consistent && photometric && !MovedTooMuch(e, c, e.map_gain_t);
}

}  // namespace

GuardVerdict DecideGuard(const GuardEvidence& e, const OnlineAdapterConfig& c) {
  GuardVerdict v;
  if (!c.guard) {
    v.accept = true;
    return v;
  }
  const bool map_worse = c.map_agreement && std::isfinite(e.map_err_serving) &&
                         e.map_err_candidate > e.map_err_serving + c.map_agreement_tolerance;
  const bool moved_too_much = MovedTooMuch(e, c, e.gain_t);
  const double bar = e.err_serving * (1.0 - c.min_improvement);
  // The initial weights win only when they are the best of the three; a candidate that beats
  // them too is accepted as usual.
  v.revert = std::isfinite(e.err_initial) && e.err_initial < bar &&
             !(std::isfinite(e.err_candidate) && e.err_candidate < e.err_initial);
  // A gain must also be consistent across the held-out pixels (min_gain_t; NaN fails).
  const bool consistent = c.min_gain_t <= 0 || e.gain_t >= c.min_gain_t;
  const bool lower = std::isfinite(e.err_candidate) && e.err_candidate < bar;
  const bool photometric_passes = lower && consistent && !moved_too_much && !map_worse;
  const bool map_passes = c.guard_judge != "photometric" && MapTestPasses(e, c);
  if (c.guard_judge != "photometric" && v.revert && std::isfinite(e.map_err_serving)) {
    // Not back to weights that agree less with the map than the serving ones, nor than a
    // candidate that passes the map test.
    v.revert = std::isfinite(e.map_err_initial) && e.map_err_initial <= e.map_err_serving &&
               !(map_passes && e.map_err_candidate < e.map_err_initial);
  }
  v.by_map = !v.revert && map_passes && !(c.guard_judge == "either" && photometric_passes);
  v.accept = !v.revert && (c.guard_judge == "map" ? map_passes : photometric_passes || map_passes);
  const bool rejected = !v.revert && !v.accept;
  v.map_not_better = c.guard_judge == "map" && rejected;
  // The photometric test's reasons, where that test decides.
  const bool photometric_rejected = rejected && c.guard_judge != "map" && lower;
  v.inconsistent = photometric_rejected && !consistent;
  v.moved_too_much = photometric_rejected && consistent && moved_too_much;
  v.map_worse = photometric_rejected && consistent && !moved_too_much && map_worse;
  return v;
}

}  // namespace adaptive_mvs
