// The guard's decision on its own, from the figures it measured (no network involved).
#include "adaptive_mvs/learn/guard_verdict.h"

#include <gtest/gtest.h>

namespace adaptive_mvs {
namespace {

OnlineAdapterConfig Guarded() {
  OnlineAdapterConfig c;
  c.guard = true;
  c.min_improvement = 0.01;
  c.min_gain_t = 2.0;
  return c;
}

GuardEvidence Lower(double candidate = 0.90, double serving = 1.0, double t = 3.0) {
  GuardEvidence e;
  e.err_candidate = candidate;
  e.err_serving = serving;
  e.gain_t = t;
  return e;
}

int Flags(const GuardVerdict& v) {
  return v.accept + v.revert + v.inconsistent + v.moved_too_much + v.map_worse;
}

TEST(GuardVerdictTest, AcceptsAConsistentlyLowerCandidateOnly) {
  const OnlineAdapterConfig c = Guarded();
  EXPECT_TRUE(DecideGuard(Lower(), c).accept);
  // Not lower by min_improvement (1 %): rejected, with no other reason.
  const GuardVerdict flat = DecideGuard(Lower(0.995), c);
  EXPECT_FALSE(flat.accept);
  EXPECT_EQ(Flags(flat), 0);
  // Lower, but not consistently (t < min_gain_t, or not measured).
  for (double t : {1.0, static_cast<double>(NAN)}) {
    const GuardVerdict v = DecideGuard(Lower(0.9, 1.0, t), c);
    EXPECT_FALSE(v.accept);
    EXPECT_TRUE(v.inconsistent);
    EXPECT_EQ(Flags(v), 1);
  }
  // No candidate error (a non-finite forward pass): never accepted.
  EXPECT_FALSE(DecideGuard(Lower(NAN), c).accept);
  // min_gain_t 0 turns the consistency test off.
  OnlineAdapterConfig any_gain = c;
  any_gain.min_gain_t = 0;
  EXPECT_TRUE(DecideGuard(Lower(0.9, 1.0, NAN), any_gain).accept);
  // Without the guard everything is accepted.
  OnlineAdapterConfig off = c;
  off.guard = false;
  EXPECT_TRUE(DecideGuard(Lower(2.0, 1.0, -5), off).accept);
}

TEST(GuardVerdictTest, RevertsOnlyWhenTheInitialWeightsAreTheBestOfThree) {
  const OnlineAdapterConfig c = Guarded();
  GuardEvidence e = Lower(0.95, 1.0);
  e.err_initial = 0.9;  // better than both
  const GuardVerdict back = DecideGuard(e, c);
  EXPECT_TRUE(back.revert);
  EXPECT_FALSE(back.accept);
  EXPECT_EQ(Flags(back), 1);
  e.err_candidate = 0.85;  // the candidate beats the initial weights too: accepted as usual
  const GuardVerdict ahead = DecideGuard(e, c);
  EXPECT_TRUE(ahead.accept);
  EXPECT_FALSE(ahead.revert);
  e.err_initial = 0.995;  // not lower than the serving weights by min_improvement
  e.err_candidate = 1.2;
  EXPECT_FALSE(DecideGuard(e, c).revert);
}

TEST(GuardVerdictTest, MovedDepthNeedsAStrongGainAndTheMapMustNotAgreeLess) {
  OnlineAdapterConfig c = Guarded();
  c.max_moved_fraction = 0.2;
  c.moved_gain_t = 5.0;
  GuardEvidence e = Lower(0.9, 1.0, 3.0);
  e.moved = 0.3;
  GuardVerdict v = DecideGuard(e, c);
  EXPECT_FALSE(v.accept);
  EXPECT_TRUE(v.moved_too_much);
  EXPECT_EQ(Flags(v), 1);
  e.gain_t = 6.0;  // a strong gain may move that much
  EXPECT_TRUE(DecideGuard(e, c).accept);
  e.moved = 0.1;  // or a weak one that moves little
  e.gain_t = 3.0;
  EXPECT_TRUE(DecideGuard(e, c).accept);

  c.map_agreement = true;
  c.map_agreement_tolerance = 0.005;
  e.map_err_serving = 0.05;
  e.map_err_candidate = 0.054;  // within the tolerance
  EXPECT_TRUE(DecideGuard(e, c).accept);
  e.map_err_candidate = 0.06;
  v = DecideGuard(e, c);
  EXPECT_FALSE(v.accept);
  EXPECT_TRUE(v.map_worse);
  EXPECT_EQ(Flags(v), 1);
  e.map_err_serving = NAN;  // no map depth on these windows: the test does not apply
  EXPECT_TRUE(DecideGuard(e, c).accept);
}

// A candidate that learnt the map's depth: closer to the held-out targets, consistently, with
// a photometric error that the textureless pixels keep flat (no photometric gain).
GuardEvidence CloserToTheMap(double map_candidate = 0.040, double t = 3.0) {
  GuardEvidence e = Lower(1.004, 1.0, -0.5);
  e.map_err_serving = 0.050;
  e.map_err_candidate = map_candidate;
  e.map_gain_t = t;
  return e;
}

TEST(GuardVerdictTest, TheMapJudgeAcceptsAConsistentGainAgainstTheHeldOutTargets) {
  OnlineAdapterConfig c = Guarded();
  const GuardEvidence e = CloserToTheMap();
  EXPECT_FALSE(DecideGuard(e, c).accept);  // photometric: no gain
  for (const char* judge : {"map", "either"}) {
    c.guard_judge = judge;
    const GuardVerdict v = DecideGuard(e, c);
    EXPECT_TRUE(v.accept) << judge;
    EXPECT_TRUE(v.by_map) << judge;
    // Not consistently closer (t below min_gain_t, or no tiles), or not closer by 1 %.
    for (const GuardEvidence& weak :
         {CloserToTheMap(0.040, 1.0), CloserToTheMap(0.040, NAN), CloserToTheMap(0.0499)}) {
      EXPECT_FALSE(DecideGuard(weak, c).accept) << judge;
    }
    // Closer to the map at the cost of the photometric error beyond its tolerance (1 %).
    GuardEvidence blurred = e;
    blurred.err_candidate = 1.02;
    EXPECT_FALSE(DecideGuard(blurred, c).accept) << judge;
    // No targets on the held-out windows: the map test cannot pass.
    GuardEvidence no_map = e;
    no_map.map_err_serving = no_map.map_err_candidate = NAN;
    EXPECT_FALSE(DecideGuard(no_map, c).accept) << judge;
  }
  // map: the photometric gain alone is not enough, and a rejection says it was the map.
  c.guard_judge = "map";
  GuardEvidence photometric_only = Lower();
  photometric_only.map_err_serving = 0.05;
  photometric_only.map_err_candidate = 0.06;
  GuardVerdict v = DecideGuard(photometric_only, c);
  EXPECT_FALSE(v.accept);
  EXPECT_TRUE(v.map_not_better);
  // either: it is, and the photometric test keeps its name for it.
  c.guard_judge = "either";
  v = DecideGuard(photometric_only, c);
  EXPECT_TRUE(v.accept);
  EXPECT_FALSE(v.by_map);
  EXPECT_FALSE(v.map_not_better);
  // Photometrically lower but not consistently, consistently closer to the map: accepted by
  // the map, with no reason of a rejection set.
  GuardEvidence both = CloserToTheMap();
  both.err_candidate = 0.9;
  both.gain_t = 0.5;
  v = DecideGuard(both, c);
  EXPECT_TRUE(v.accept);
  EXPECT_TRUE(v.by_map);
  EXPECT_EQ(Flags(v), 1);
}

TEST(GuardVerdictTest, TheMapJudgeDoesNotRevertToWeightsThatAgreeLessWithTheMap) {
  OnlineAdapterConfig c = Guarded();
  c.guard_judge = "either";
  GuardEvidence e = CloserToTheMap(0.052, 0.0);  // the candidate fails both tests
  e.err_initial = 0.95;                          // the initial weights reconstruct the views best
  e.map_err_initial = 0.060;  // but agree less with the map than the serving weights
  EXPECT_FALSE(DecideGuard(e, c).revert);
  e.map_err_initial = 0.045;
  EXPECT_TRUE(DecideGuard(e, c).revert);
  // A candidate that passes the map test and beats the initial weights there is accepted.
  e.map_err_candidate = 0.040;
  e.map_gain_t = 3.0;
  const GuardVerdict v = DecideGuard(e, c);
  EXPECT_TRUE(v.accept);
  EXPECT_FALSE(v.revert);
  // photometric: the map plays no part in a revert.
  c.guard_judge = "photometric";
  e.map_err_initial = 0.060;
  EXPECT_TRUE(DecideGuard(e, c).revert);
}

}  // namespace
}  // namespace adaptive_mvs
