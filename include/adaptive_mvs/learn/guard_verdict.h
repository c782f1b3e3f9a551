// The adaptation guard's decision, as a pure function of what it measured on the held-out
// windows (OnlineAdapter::CheckModelLocked measures; this decides). docs/MAPPING_PIPELINE.md,
// "Online adaptation", describes each test.
#pragma once

#include <cmath>

#include "adaptive_mvs/learn/online_adapter_config.h"

namespace adaptive_mvs {

// NaN = not measured (that test is then off, or fails where a figure is required).
struct GuardEvidence {
  double err_candidate = NAN, err_serving = NAN;  // held-out photometric error
  double err_initial = NAN;  // the initial weights' when the serving ones have left them
  double gain_t = NAN;       // paired tile t statistic of the candidate's gain
  double moved = NAN;        // share of confident depth the candidate moves (max_moved_fraction)
  double map_err_serving = NAN;  // relative error against the map's consistent depth
  double map_err_candidate = NAN;
  double map_err_initial = NAN;  // scored with err_initial when the guard judges by the map
  double map_gain_t = NAN;       // paired tile t statistic of the candidate's gain on the map
};

// At most one of accept / revert is set; a rejection says why by the first reason that
// applies, in this order: inconsistent, moved_too_much, map_worse (none: not lower); with
// guard_judge map by map_not_better alone.
struct GuardVerdict {
  bool accept = false;
  bool revert = false;          // back to the initial weights, the best of the three
  bool inconsistent = false;    // lower, but the gain is not consistent (min_gain_t)
  bool moved_too_much = false;  // lower and consistent, but moves too much confident depth
  bool map_worse = false;       // ... and agrees less with the map's depth (map_agreement)
  bool map_not_better = false;  // guard_judge map: the map test fails
  bool by_map = false;          // accepted by the map test alone (with either: not the photometric)
};

// With config.guard off every candidate is accepted. guard_judge says which test accepts;
// the reasons of a rejection are those of the photometric test.
GuardVerdict DecideGuard(const GuardEvidence& e, const OnlineAdapterConfig& config);

}  // namespace adaptive_mvs
