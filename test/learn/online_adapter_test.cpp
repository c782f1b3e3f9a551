#include "adaptive_mvs/learn/online_adapter.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <iostream>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/learn/objectives.h"
#include "adaptive_mvs/learn/worker_thread.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

namespace fs = std::filesystem;

class OnlineAdapterTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    torch::manual_seed(0);
    at::set_num_threads(2);
    const std::vector<Frame> frames = test::RenderFrames("indoor-room", 10, 160, 128);
    model_ = new AdaptiveMvsNet(LoadCheckpoint(test::DefaultModelFile(), torch::kCPU, &info_));
    const std::vector<double> hyps =
        SampleDepthHypotheses(info_.config.depth_min, info_.config.depth_max,
                              info_.config.num_depths, info_.config.depth_sampling);
    windows_ = new std::vector<TrainingExample>();
    for (size_t r = 2; r + 2 < frames.size(); ++r) {  // reference r, neighbours r-2 and r+2
      MultiViewSample s;
      s.name = "window " + std::to_string(r);
      for (size_t i : {r, r - 2, r + 2}) {
        ViewData v;
        v.id = static_cast<int>(i);
        v.image = frames[i].image;
        v.camera = frames[i].camera;
        v.T_world_cam = frames[i].T_world_cam;
        s.views.push_back(v);
      }
      s.depth_hypotheses = hyps;
      s.depth_min = hyps.front();
      s.depth_max = hyps.back();
      TrainingExample ex;
      ex.name = s.name;
      ex.input = SampleToInput(s, -1, torch::kCPU);
      windows_->push_back(ex);
    }
  }
  static void TearDownTestSuite() {
    delete windows_;
    delete model_;
  }

  static OnlineAdapterConfig Config() {
    OnlineAdapterConfig c;
    c.lr = 1e-4;
    c.threads = 2;
    c.holdout_every = 3;
    c.validate_every = 2;
    c.divergence_warmup = 2;
    c.min_improvement = 0;  // the guard's plain comparison (the tests set what they test)
    c.step_windows = 1;
    return c;
  }
  // The guard's tests: steps large enough to move the weights within a few steps, every second
  // window held out, and no restart or divergence to interfere with the decisions.
  static OnlineAdapterConfig GuardConfig() {
    OnlineAdapterConfig c = Config();
    c.lr = 1e-3;
    c.holdout_every = 2;
    c.reset_after_rejections = 100;
    c.divergence_factor = 1e9;
    return c;
  }
  // Steps without the guard, each accepted, large enough to move the weights.
  static OnlineAdapterConfig UnguardedConfig() {
    OnlineAdapterConfig c = Config();
    c.guard = false;
    c.validate_every = 1;
    c.lr = 1e-3;
    return c;
  }
  // The first window with its source images shifted sideways by 6 pixels: a depth fitted to it
  // only explains those images (wrong depth for the scene), and copies of it held out make the
  // photometric guard accept that fit.
  static TrainingExample ShiftedWindow() {
    TrainingExample shifted = windows_->at(0);
    shifted.name = "shifted sources";
    shifted.input.images = shifted.input.images.clone();
    for (int v : {1, 2}) {
      shifted.input.images[0][v].copy_(torch::roll(shifted.input.images[0][v], {6}, {-1}));
    }
    return shifted;
  }
  // The weights the adapter saves, read back by name.
  static std::map<std::string, torch::Tensor> SavedTensors(OnlineAdapter& a) {
    const fs::path path = fs::path(test::MakeScratchDir("amvs_online")) / "online.pt";
    a.SaveWeights(path.string());
    AdaptiveMvsNet saved = LoadCheckpoint(path.string(), torch::kCPU);
    fs::remove_all(path.parent_path());
    return NamedTensors(*saved);
  }
  static std::vector<torch::Tensor> Tensors(const WeightSet& w) { return w.tensors; }
  static bool Equal(const WeightSet& a, const WeightSet& b) {
    if (a.tensors.size() != b.tensors.size()) return false;
    for (size_t i = 0; i < a.tensors.size(); ++i) {
      if (!torch::equal(a.tensors[i], b.tensors[i])) return false;
    }
    return true;
  }

  static AdaptiveMvsNet* model_;
  static CheckpointInfo info_;
  static std::vector<TrainingExample>* windows_;
};
AdaptiveMvsNet* OnlineAdapterTest::model_ = nullptr;
CheckpointInfo OnlineAdapterTest::info_;
std::vector<TrainingExample>* OnlineAdapterTest::windows_ = nullptr;

TEST_F(OnlineAdapterTest, InjectedNanRollsBackAndAdaptationGoesOn) {
  OnlineAdapterConfig c = Config();
  c.guard = false;
  c.validate_every = 1;
  OnlineAdapter a(c, **model_, info_, torch::kCPU);
  const auto initial = a.serving();
  a.AddWindow(windows_->at(0));
  ASSERT_TRUE(a.StepOnce());
  EXPECT_EQ(a.stats().steps, 1);
  EXPECT_EQ(a.stats().accepted_updates, 1);
  const auto after_good = a.serving();
  EXPECT_FALSE(Equal(*initial, *after_good));

  OnlineAdapter b(c, **model_, info_, torch::kCPU);
  TrainingExample poisoned = windows_->at(0);
  poisoned.input.images = poisoned.input.images.clone();
  poisoned.input.images[0][1].fill_(NAN);  // a neighbour image full of NaN
  b.AddWindow(poisoned);
  ASSERT_TRUE(b.StepOnce());
  const AdaptationStats s = b.stats();
  EXPECT_EQ(s.rollbacks, 1);
  EXPECT_EQ(s.steps, 0);
  EXPECT_EQ(s.state, "rolled-back");
  EXPECT_NE(s.last_event.find("rolled back"), std::string::npos) << s.last_event;
  EXPECT_TRUE(Equal(*b.serving(), *initial)) << "the serving weights never saw the NaN";
  // After the rollback the candidate is clean: a good window adapts normally.
  b.Reset();
  b.AddWindow(windows_->at(0));
  ASSERT_TRUE(b.StepOnce());
  EXPECT_EQ(b.stats().steps, 1);
  EXPECT_TRUE(std::isfinite(b.stats().loss));
}

TEST_F(OnlineAdapterTest, ExplodingLossIsADivergence) {
  OnlineAdapterConfig c = Config();
  c.guard = false;
  c.divergence_factor = 1.5;
  c.divergence_warmup = 2;
  c.holdout_every = 1000;
  TrainingExample noisy = windows_->at(0);
  noisy.input.images = noisy.input.images.clone();
  noisy.input.images[0][1].copy_(torch::rand_like(noisy.input.images[0][1]));
  noisy.input.images[0][2].copy_(torch::rand_like(noisy.input.images[0][2]));
  OnlineAdapterConfig only_noise = c;
  only_noise.replay_size = 1;
  OnlineAdapter d(only_noise, **model_, info_, torch::kCPU);
  d.AddWindow(windows_->at(0));
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(d.StepOnce());
  ASSERT_EQ(d.stats().rollbacks, 0);
  d.AddWindow(noisy);  // replaces the clean window (replay_size 1)
  ASSERT_TRUE(d.StepOnce());
  EXPECT_EQ(d.stats().rollbacks, 1) << d.stats().last_event;
  EXPECT_NE(d.stats().last_event.find("running mean"), std::string::npos) << d.stats().last_event;
}

TEST_F(OnlineAdapterTest, TauStaysFrozenAndWeightsSave) {
  OnlineAdapter a(UnguardedConfig(), **model_, info_, torch::kCPU);
  for (int i = 0; i < 4; ++i) a.AddWindow(windows_->at(i));
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(a.StepOnce());
  const auto before = NamedTensors(**model_);
  const auto after = SavedTensors(a);
  int changed = 0;
  for (const auto& [name, t] : before) {
    const bool same = torch::equal(t, after.at(name));
    if (IsConfidenceParameter(name)) {
      EXPECT_TRUE(same) << name << " (tau) changed";
    } else if (!same) {
      ++changed;
    }
  }
  EXPECT_GT(changed, 10);
}

// meta_sgd: plain SGD with each tensor at the rate the weights carry. At one rate for all it
// is the sgd optimiser at that rate, bit for bit; a tensor whose rate is 10x steps 10x as far.
TEST_F(OnlineAdapterTest, MetaSgdStepsEachTensorAtItsLearnedRate) {
  OnlineAdapterConfig c = Config();
  c.guard = false;
  c.validate_every = 1;
  c.optimizer = "sgd";
  c.lr = 1e-3;
  const std::string fast = "feature.conv0.conv.weight";
  size_t fast_index = 0;
  CheckpointInfo with_rates = info_;
  {
    size_t i = 0;
    for (const auto& p : (*model_)->named_parameters(true)) {
      if (p.key() == fast) fast_index = i;
      with_rates.inner_rates[p.key()] = p.key() == fast ? 1e-2 : 1e-3;
      ++i;
    }
  }
  auto one_step = [&](const OnlineAdapterConfig& config, const CheckpointInfo& info) {
    OnlineAdapter a(config, **model_, info, torch::kCPU);
    a.AddWindow(windows_->at(0));
    EXPECT_TRUE(a.StepOnce());
    EXPECT_EQ(a.stats().accepted_updates, 1);
    return Tensors(*a.serving());
  };
  const std::vector<torch::Tensor> start = Tensors(*CaptureWeights(**model_, 0));
  const std::vector<torch::Tensor> sgd = one_step(c, info_);
  OnlineAdapterConfig meta = c;
  meta.optimizer = "meta_sgd";
  meta.lr = 0.5;  // unused by meta_sgd
  const std::vector<torch::Tensor> learned = one_step(meta, with_rates);
  int moved = 0;
  for (size_t i = 0; i < start.size(); ++i) {
    if (i == fast_index) continue;
    EXPECT_TRUE(torch::equal(learned[i], sgd[i])) << "tensor " << i;
    moved += !torch::equal(sgd[i], start[i]);
  }
  EXPECT_GT(moved, 10);
  const torch::Tensor sgd_step = sgd[fast_index] - start[fast_index];
  const torch::Tensor learned_step = learned[fast_index] - start[fast_index];
  // Differences of float weights: exact to about 1e-7 (their rounding), the steps far larger.
  ASSERT_GT(sgd_step.abs().max().item<double>(), 1e-5);
  EXPECT_TRUE(torch::allclose(learned_step, 10 * sgd_step, /*rtol=*/1e-3, /*atol=*/1e-6))
      << (learned_step - 10 * sgd_step).abs().max().item<double>();
  // rate_scale multiplies every rate; the reported rate is the median one.
  meta.rate_scale = 0.1;
  {
    OnlineAdapter a(meta, **model_, with_rates, torch::kCPU);
    EXPECT_DOUBLE_EQ(a.stats().lr, 1e-4);
    a.AddWindow(windows_->at(0));
    ASSERT_TRUE(a.StepOnce());
    const torch::Tensor scaled = Tensors(*a.serving())[fast_index] - start[fast_index];
    EXPECT_TRUE(torch::allclose(scaled, sgd_step, /*rtol=*/1e-3, /*atol=*/1e-6));
    // Adapted weights keep their rates, so that they adapt on from where they were.
    const fs::path path = fs::path(test::MakeScratchDir("amvs_meta_sgd")) / "meta_sgd.pt";
    a.SaveWeights(path.string());
    EXPECT_EQ(ReadCheckpointInfo(path.string()).inner_rates, with_rates.inner_rates);
    fs::remove_all(path.parent_path());
  }
  // Weights without learned rates, or with some missing, are refused by name.
  auto refused = [&](const CheckpointInfo& info, const std::string& why) {
    try {
      OnlineAdapter a(meta, **model_, info, torch::kCPU);
      ADD_FAILURE() << "meta_sgd accepted weights without their rates";
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("adaptation_optimizer"), std::string::npos) << what;
      EXPECT_NE(what.find(why), std::string::npos) << what;
      EXPECT_NE(what.find("--meta-learn-rates"), std::string::npos) << what;
    }
  };
  refused(info_, "these weights carry none");
  CheckpointInfo partial = with_rates;
  partial.inner_rates.erase(fast);
  refused(partial, "lack it for 1 of");
}

// adaptation_parts: the steps update the named parts only; every other tensor (and buffer)
// keeps the initial weights. Names outside the network's parts are refused.
TEST_F(OnlineAdapterTest, OnlyTheAdaptedPartsChange) {
  const OnlineAdapterConfig c = UnguardedConfig();
  const auto changed_parts = [&](const std::string& parts) {
    OnlineAdapterConfig config = c;
    config.parts = parts;
    config.Validate();
    OnlineAdapter a(config, **model_, info_, torch::kCPU);
    for (int i = 0; i < 3; ++i) a.AddWindow(windows_->at(i));
    for (int i = 0; i < 2; ++i) EXPECT_TRUE(a.StepOnce());
    std::map<std::string, int> changed;  // part -> tensors changed
    const auto after = SavedTensors(a);
    for (const auto& [name, t] : NamedTensors(**model_)) {
      if (!torch::equal(t, after.at(name))) ++changed[name.substr(0, name.find('.'))];
    }
    return changed;
  };
  const std::map<std::string, int> feature = changed_parts("feature");
  ASSERT_EQ(feature.size(), 1u) << "parts changed: " << feature.size();
  EXPECT_EQ(feature.begin()->first, "feature");
  EXPECT_GT(feature.begin()->second, 5);
  const std::map<std::string, int> two = changed_parts(" cost_regularization , feature");
  EXPECT_EQ(two.size(), 2u);
  EXPECT_EQ(two.count("cost_regularization") + two.count("feature"), 2u);
  const std::map<std::string, int> all = changed_parts("all");
  EXPECT_EQ(all.count("confidence"), 0u) << "C_tau is never adapted";
  EXPECT_EQ(all.size(), info_.config.refine ? 3u : 2u);

  for (const std::string bad : {"features", "feature,,refine", "all,feature", "confidence", ""}) {
    OnlineAdapterConfig config = c;
    config.parts = bad;
    try {
      config.Validate();
      ADD_FAILURE() << "accepted adaptation_parts '" << bad << "'";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("adaptation_parts"), std::string::npos) << e.what();
    }
  }
  // A part the weights do not have: the network without its refinement.
  CheckpointInfo bare_info = info_;
  bare_info.config.refine = false;
  AdaptiveMvsNet bare(bare_info.config);
  OnlineAdapterConfig config = c;
  config.parts = "feature,refine";
  try {
    OnlineAdapter a(config, *bare, bare_info, torch::kCPU);
    ADD_FAILURE() << "adapted a refinement the weights do not have";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no part 'refine'"), std::string::npos) << e.what();
  }
}

TEST_F(OnlineAdapterTest, GuardRejectsACandidateThatReconstructsWorse) {
  OnlineAdapterConfig c = Config();
  c.optimizer = "sgd";
  c.lr = 0.5;  // far too large: the candidate is wrecked
  c.grad_clip = 0;
  c.divergence_factor = 1e9;  // let it through to the guard
  c.holdout_every = 2;
  c.validate_every = 2;
  c.reset_after_rejections = 1;
  OnlineAdapter a(c, **model_, info_, torch::kCPU);
  for (const auto& w : *windows_) a.AddWindow(w);
  ASSERT_GT(a.stats().holdout_windows, 0);
  const auto initial = a.serving();
  for (int i = 0; i < 2; ++i) a.StepOnce();
  const AdaptationStats s = a.stats();
  if (s.rollbacks == 0) {
    EXPECT_EQ(s.rejected_updates, 1)
        << "serving " << s.holdout_error_serving << " candidate " << s.holdout_error_candidate;
    EXPECT_GT(s.holdout_error_candidate, s.holdout_error_serving);
  }
  EXPECT_EQ(s.accepted_updates, 0);
  EXPECT_TRUE(Equal(*a.serving(), *initial));
  EXPECT_EQ(a.serving()->version, 0);
}

// min_gain_t: a candidate with a lower mean held-out error is accepted only when its gain is
// consistent across the held-out tiles. The same steps (deterministic) give the same
// candidate and t statistic; a real gain on clean windows passes the default bar, a bar
// above its t rejects it and says why.
TEST_F(OnlineAdapterTest, GuardAcceptsOnlyAGainThatIsConsistentAcrossTheHeldOutPixels) {
  double t_seen = NAN;
  for (const double bar : {0.0, OnlineAdapterConfig().min_gain_t, 1e6}) {
    SCOPED_TRACE("min_gain_t " + std::to_string(bar));
    OnlineAdapterConfig c = GuardConfig();
    c.min_gain_t = bar;
    c.validate_every = 4;
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    const auto initial = a.serving();
    for (const auto& w : *windows_) a.AddWindow(w);
    for (int i = 0; i < 4; ++i) ASSERT_TRUE(a.StepOnce());
    const AdaptationStats s = a.stats();
    ASSERT_LT(s.holdout_error_candidate, s.holdout_error_serving) << "the steps lower the error";
    ASSERT_TRUE(std::isfinite(s.holdout_gain_t));
    if (std::isnan(t_seen)) {
      t_seen = s.holdout_gain_t;
      RecordProperty("gain_t", std::to_string(t_seen));
    }
    EXPECT_DOUBLE_EQ(s.holdout_gain_t, t_seen) << "the same candidate";
    if (bar < 1e6) {
      EXPECT_GE(s.holdout_gain_t, OnlineAdapterConfig().min_gain_t) << "a real gain";
      EXPECT_EQ(s.accepted_updates, 1) << s.last_event;
      EXPECT_EQ(s.rejected_inconsistent, 0);
      EXPECT_FALSE(Equal(*a.serving(), *initial));
    } else {
      EXPECT_EQ(s.accepted_updates, 0);
      EXPECT_EQ(s.rejected_updates, 1);
      EXPECT_EQ(s.rejected_inconsistent, 1);
      EXPECT_NE(s.last_event.find("not consistent"), std::string::npos) << s.last_event;
      EXPECT_TRUE(Equal(*a.serving(), *initial));
    }
  }
}

// Weights the guard accepted on one part of a sequence and that reconstruct the next part worse
// than the initial weights go back to the initial ones; with revert_to_initial off they stay,
// also when the keep term (keep_weight) has the initial weights at hand. The candidate is fitted to
// a window whose source images are shifted sideways (a depth that only explains those images), held
// out in copies, so the guard accepts it; the held-out set is then filled with clean windows of the
// scene.
TEST_F(OnlineAdapterTest, WeightsThatFailOnNewWindowsRevertToTheInitialOnes) {
  const TrainingExample shifted = ShiftedWindow();
  for (const auto& [revert, keep] : {std::pair{true, 0.0}, {false, 0.0}, {false, 1e-9}}) {
    SCOPED_TRACE(revert ? "revert_to_initial" : keep > 0 ? "no revert, keep term" : "no revert");
    OnlineAdapterConfig c = GuardConfig();
    c.revert_to_initial = revert;
    c.keep_weight = keep;
    c.holdout_size = 3;
    c.replay_size = 3;
    c.validate_every = 6;
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    const auto initial = a.serving();
    for (int i = 0; i < 6; ++i) a.AddWindow(shifted);  // 3 trained on, 3 held out
    for (int i = 0; i < 6; ++i) ASSERT_TRUE(a.StepOnce());
    AdaptationStats s = a.stats();
    ASSERT_EQ(s.accepted_updates, 1)
        << "fitted: " << s.holdout_error_candidate << " initial: " << s.holdout_error_serving
        << "; " << s.last_event;
    const auto adapted = a.serving();
    ASSERT_FALSE(Equal(*adapted, *initial));
    // New views: clean windows replace the held-out ones (the buffer keeps the shifted one).
    for (int i = 1; i <= 3; ++i) {
      a.AddWindow(shifted);
      a.AddWindow(windows_->at(i));
    }
    ASSERT_EQ(a.stats().holdout_windows, 3);
    for (int i = 0; i < 6; ++i) ASSERT_TRUE(a.StepOnce());
    s = a.stats();
    if (revert) {
      EXPECT_EQ(s.reverts, 1) << "serving " << s.holdout_error_serving << ", candidate "
                              << s.holdout_error_candidate << "; " << s.last_event;
      EXPECT_TRUE(Equal(*a.serving(), *initial)) << "the serving weights are the initial ones";
      EXPECT_EQ(a.serving()->version, adapted->version + 1);
      EXPECT_NE(s.last_event.find("back to the initial weights"), std::string::npos)
          << s.last_event;
    } else {
      EXPECT_EQ(s.reverts, 0);
      EXPECT_FALSE(Equal(*a.serving(), *initial));
    }
  }
}

// The moved-depth share: pixels whose depth changed by more than the threshold, counted over
// the reference's confident, finite pixels only.
TEST(MovedDepthFractionTest, CountsConfidentPixelsThatMovedByMoreThanTheThreshold) {
  const torch::Tensor depth = torch::full({4, 5}, 2.0);
  torch::Tensor confidence = torch::ones({4, 5});
  confidence[0] = 0.1;  // row 0: not confident, never counted
  torch::Tensor other = depth.clone();
  other[0] = 9.0;      // moved, but not counted
  other[1][0] = 2.2;   // +10 %: moved
  other[1][1] = 1.8;   // -10 %: moved
  other[1][2] = 2.06;  // +3 %: not moved
  other[2][0] = NAN;   // not finite: not counted
  const std::vector<std::pair<torch::Tensor, torch::Tensor>> ref = {{depth, confidence}};
  const std::vector<std::pair<torch::Tensor, torch::Tensor>> cand = {{other, confidence}};
  EXPECT_NEAR(MovedDepthFraction(ref, cand, 0.05, 0.5), 2.0 / 14.0, 1e-12);
  EXPECT_NEAR(MovedDepthFraction(ref, cand, 0.02, 0.5), 3.0 / 14.0, 1e-12);
  EXPECT_NEAR(MovedDepthFraction(ref, cand, 0.05, 0.0), 7.0 / 19.0, 1e-12);
  EXPECT_EQ(MovedDepthFraction(ref, ref, 0.05, 0.5), 0.0);
  EXPECT_TRUE(std::isnan(MovedDepthFraction(ref, cand, 0.05, 0.99 + 0.02)));
}

// max_moved_fraction: the candidate fitted to windows with shifted sources (a depth that only
// explains those images: damage to the rendered scene's depth) lowers the held-out error of
// copies of them, so the photometric guard alone accepts it. It moves most of the confident
// depth, so with the moved-depth bar it needs a gain t it does not reach, and it is rejected.
TEST_F(OnlineAdapterTest, GuardRejectsACandidateThatMovesMuchConfidentDepthWithoutAStrongGain) {
  const TrainingExample shifted = ShiftedWindow();
  for (const bool judge_moves : {false, true}) {
    SCOPED_TRACE(judge_moves ? "moved-depth bar" : "photometric guard alone");
    OnlineAdapterConfig c = GuardConfig();
    c.holdout_size = 3;
    c.replay_size = 3;
    c.validate_every = 6;
    c.max_moved_fraction = judge_moves ? 0.02 : 0;
    c.move_min_confidence = 0;
    c.moved_gain_t = 1e9;
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    const auto initial = a.serving();
    for (int i = 0; i < 6; ++i) a.AddWindow(shifted);
    for (int i = 0; i < 6; ++i) ASSERT_TRUE(a.StepOnce());
    const AdaptationStats s = a.stats();
    if (!judge_moves) {
      EXPECT_EQ(s.accepted_updates, 1) << s.last_event;
      EXPECT_TRUE(std::isnan(s.holdout_moved_fraction));
      EXPECT_FALSE(Equal(*a.serving(), *initial));
      continue;
    }
    EXPECT_EQ(s.accepted_updates, 0) << s.last_event;
    EXPECT_EQ(s.rejected_moved, 1);
    EXPECT_EQ(s.rejected_updates, 1);
    EXPECT_GT(s.holdout_moved_fraction, 0.02);
    EXPECT_LE(s.holdout_moved_fraction, 1.0);
    EXPECT_NE(s.last_event.find("moves"), std::string::npos) << s.last_event;
    EXPECT_TRUE(Equal(*a.serving(), *initial));
  }
}

// map_agreement: the same fitted candidate, the held-out windows carrying as the map's
// consistent depth what the start weights inferred there (as a map built while they served
// would). The candidate moves the depth away from it, so with the map test it is rejected
// although its photometric error is lower; a tolerance above the change lets it through.
TEST_F(OnlineAdapterTest, GuardRejectsACandidateThatAgreesLessWithTheMapsDepth) {
  TrainingExample shifted = ShiftedWindow();
  {
    AdaptiveMvsNetImpl& m = **model_;
    m.eval();
    torch::NoGradGuard no_grad;
    const MvsOutput out = m.forward(shifted.input);
    shifted.depth_target = out.depth.clone();
    shifted.mask_target = out.photometric_confidence > 0.3;
    ASSERT_GT(shifted.mask_target.sum().item<int64_t>(), 50);
  }
  for (const double tolerance : {-1.0, 0.0, 0.9}) {
    const bool judge = tolerance >= 0;
    SCOPED_TRACE(judge ? "map agreement, tolerance " + std::to_string(tolerance)
                       : "photometric guard alone");
    OnlineAdapterConfig c = GuardConfig();
    c.holdout_size = 3;
    c.replay_size = 3;
    c.validate_every = 6;
    c.map_agreement = judge;
    c.map_agreement_tolerance = judge ? tolerance : 0;
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    for (int i = 0; i < 6; ++i) a.AddWindow(shifted);
    for (int i = 0; i < 6; ++i) ASSERT_TRUE(a.StepOnce());
    const AdaptationStats s = a.stats();
    EXPECT_LT(s.holdout_map_error_serving, 1e-5) << "the start weights made the map";
    EXPECT_GT(s.holdout_map_error_candidate, 0.01) << "the fitted depth moved away from it";
    if (!judge || tolerance > 0.5) {
      EXPECT_EQ(s.accepted_updates, 1) << s.last_event;
      EXPECT_EQ(s.rejected_map, 0);
      continue;
    }
    EXPECT_EQ(s.accepted_updates, 0) << s.last_event;
    EXPECT_EQ(s.rejected_map, 1);
    EXPECT_NE(s.last_event.find("map"), std::string::npos) << s.last_event;
  }
}

// guard_judge map: the same fitted candidate as above (photometrically better, away from the
// map's depth) is rejected as not closer to the map; a candidate that learns a target the
// held-out copies carry too (the start depth 10 % further) is accepted by the map test alone,
// whatever the photometric error says, once that error may rise (map_photometric_tolerance).
TEST_F(OnlineAdapterTest, TheMapJudgeAcceptsWhatAgreesBetterWithTheMapAndNothingElse) {
  const auto with_target = [&](TrainingExample w, double scale) {
    AdaptiveMvsNetImpl& m = **model_;
    m.eval();
    torch::NoGradGuard no_grad;
    const MvsOutput out = m.forward(w.input);
    w.depth_target = out.depth.clone() * scale;
    w.mask_target = out.photometric_confidence > 0.3;
    return w;
  };
  const auto run = [&](const TrainingExample& w, const std::string& judge, double self_weight) {
    OnlineAdapterConfig c = GuardConfig();
    c.holdout_size = 3;
    c.replay_size = 3;
    c.validate_every = 6;
    c.guard_judge = judge;
    c.map_photometric_tolerance = 0.9;
    c.self_weight = self_weight;
    c.selftrain_weight = self_weight > 0 ? 0 : 1;
    c.Validate();
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    for (int i = 0; i < 6; ++i) a.AddWindow(w);
    for (int i = 0; i < 6; ++i) EXPECT_TRUE(a.StepOnce());
    return a.stats();
  };
  const TrainingExample shifted = with_target(ShiftedWindow(), 1.0);
  AdaptationStats s = run(shifted, "map", 1.0);
  EXPECT_EQ(s.accepted_updates, 0) << s.last_event;
  EXPECT_GT(s.holdout_map_error_candidate, s.holdout_map_error_serving);
  EXPECT_NE(s.last_event.find("agree consistently better with the map"), std::string::npos)
      << s.last_event;
  s = run(shifted, "either", 1.0);  // the photometric test passes it
  EXPECT_EQ(s.accepted_updates, 1) << s.last_event;
  EXPECT_EQ(s.accepted_by_map, 0);

  const TrainingExample further = with_target(windows_->at(0), 1.1);
  ASSERT_GT(further.mask_target.sum().item<int64_t>(), 50);
  for (const char* judge : {"map", "either"}) {
    SCOPED_TRACE(judge);
    s = run(further, judge, 0.0);
    EXPECT_LT(s.holdout_map_error_candidate, 0.1 - 0.01) << "closer to the 10 % further depth";
    EXPECT_EQ(s.accepted_updates, 1) << s.last_event;
    if (std::string(judge) == "map") EXPECT_EQ(s.accepted_by_map, 1);
  }
}

// Targets alone (self_weight 0): a window without targets is not stepped on (no zero-gradient
// step that Adam's momentum would still turn into a move); one with targets is.
TEST_F(OnlineAdapterTest, TargetsAloneStepOnlyOnWindowsWithTargets) {
  OnlineAdapterConfig c = UnguardedConfig();
  c.self_weight = 0;
  c.selftrain_weight = 1;
  c.holdout_every = 1000;
  OnlineAdapter a(c, **model_, info_, torch::kCPU);
  const auto initial = a.serving();
  a.AddWindow(windows_->at(0));
  EXPECT_FALSE(a.StepOnce()) << "no target, nothing to learn";
  EXPECT_EQ(a.stats().steps, 0);
  EXPECT_TRUE(Equal(*a.serving(), *initial));
  TrainingExample with = windows_->at(1);
  {
    AdaptiveMvsNetImpl& m = **model_;
    m.eval();
    torch::NoGradGuard no_grad;
    const MvsOutput out = m.forward(with.input);
    with.depth_target = out.depth.clone() * 1.1;  // a target 10 % further
    with.mask_target = torch::ones_like(out.depth, torch::kBool);
  }
  OnlineAdapter b(c, **model_, info_, torch::kCPU);
  b.AddWindow(with);
  EXPECT_TRUE(b.StepOnce());
  EXPECT_EQ(b.stats().steps, 1);
  EXPECT_GT(b.stats().selftrain_loss, 0.05);
  EXPECT_FALSE(Equal(*b.serving(), *initial));
}

// keep_weight's loss: zero for the initial weights' own depth, the relative change elsewhere,
// and nothing from the pixels that carry a map target (they are the targets' to move).
TEST_F(OnlineAdapterTest, TheKeepLossMeasuresTheDepthChangeOffTheTargetsOnly) {
  AdaptiveMvsNetImpl& m = **model_;
  m.eval();
  TrainingExample w = windows_->at(0);
  MvsOutput out;
  {
    torch::NoGradGuard no_grad;
    out = m.forward(w.input);
  }
  const double grids = out.refined() ? 2.0 : 1.0;
  EXPECT_NEAR(KeepLoss(out, w, m).item<double>(), 0.0, 1e-6);
  MvsOutput further = out;
  further.depth = out.depth * 1.1;
  if (out.refined()) further.depth_refined = out.depth_refined * 1.1;
  EXPECT_NEAR(KeepLoss(further, w, m).item<double>(), 0.1 * grids, 1e-4);
  // The left half carries targets: moving only it costs nothing, moving the right half does.
  w.mask_target = torch::zeros_like(out.depth, torch::kBool);
  const int64_t half = out.depth.size(-1) / 2;
  w.mask_target.slice(-1, 0, half).fill_(true);
  w.depth_target = out.depth.clone();
  MvsOutput left = out;
  left.depth = out.depth.clone();
  left.depth.slice(-1, 0, half).mul_(1.5);
  EXPECT_NEAR(KeepLoss(left, w, m).item<double>(), 0.0, 1e-6);
  EXPECT_NEAR(KeepLoss(further, w, m).item<double>(), 0.1 * grids, 1e-4);
  w.mask_target.fill_(true);  // every pixel a target: nothing to keep
  EXPECT_FALSE(KeepLoss(further, w, m).defined());
}

// keep_weight in the steps: the same unguarded L_self steps move the windows' depth much less
// from the initial weights' depth with it.
TEST_F(OnlineAdapterTest, TheKeepTermHoldsTheDepthNearTheInitialWeights) {
  const auto moved = [&](double keep_weight) {
    OnlineAdapterConfig c = UnguardedConfig();
    c.keep_weight = keep_weight;
    c.divergence_factor = 1e9;
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    for (int i = 0; i < 3; ++i) a.AddWindow(windows_->at(i));
    for (int i = 0; i < 6; ++i) EXPECT_TRUE(a.StepOnce());
    AdaptiveMvsNet adapted(info_.config);
    LoadWeights(*a.serving(), *adapted);
    adapted->eval();
    torch::NoGradGuard no_grad;
    AdaptiveMvsNetImpl& m = **model_;
    m.eval();
    double change = 0;
    for (int i = 0; i < 3; ++i) {
      const torch::Tensor d0 = m.forward(windows_->at(i).input).depth;
      const torch::Tensor d1 = adapted->forward(windows_->at(i).input).depth;
      change += ((d1 - d0).abs() / d0.clamp_min(1e-6)).mean().item<double>() / 3;
    }
    return change;
  };
  const double free = moved(0), kept = moved(20);
  RecordProperty("change_free", std::to_string(free));
  RecordProperty("change_kept", std::to_string(kept));
  EXPECT_GT(free, 1e-3) << "the steps must move the depth for the test to mean anything";
  EXPECT_LT(kept, 0.5 * free);
}

// The anchor: max_drift keeps every adapted tensor within that relative distance of its
// initial value (the same steps without it go further), and the L2-SP pull (anchor_weight)
// alone shortens the distance the same SGD steps travel.
TEST_F(OnlineAdapterTest, TheAnchorBoundsTheDriftFromTheInitialWeights) {
  const auto run = [&](double anchor_weight, double max_drift) {
    OnlineAdapterConfig c = UnguardedConfig();
    c.optimizer = "sgd";
    c.lr = 0.05;
    c.divergence_factor = 1e9;
    c.anchor_weight = anchor_weight;
    c.max_drift = max_drift;
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    for (int i = 0; i < 3; ++i) a.AddWindow(windows_->at(i));
    for (int i = 0; i < 8; ++i) EXPECT_TRUE(a.StepOnce());
    EXPECT_EQ(a.stats().rollbacks, 0) << a.stats().last_event;
    // The largest relative distance of a trained tensor from its initial value.
    const auto after = SavedTensors(a);
    double worst = 0;
    for (const auto& [name, t] : NamedTensors(**model_)) {
      if (name.rfind("confidence", 0) == 0 || !t.is_floating_point() ||
          name.find("running_") != std::string::npos ||
          name.find("num_batches") != std::string::npos) {
        continue;
      }
      const double floor = 1e-3 * std::sqrt(static_cast<double>(t.numel()));
      const double d = (after.at(name) - t).norm().item<double>();
      worst = std::max(worst, d / std::max(t.norm().item<double>(), floor));
    }
    return std::make_pair(a.stats().drift, worst);
  };
  const auto [free_drift, free_worst] = run(0, 0);
  ASSERT_GT(free_worst, 0.004) << "the steps must move some tensor further than the bound";
  const auto [bound_drift, bound_worst] = run(0, 0.002);
  EXPECT_LE(bound_worst, 0.002 * (1 + 1e-4));
  EXPECT_LE(bound_drift, 0.002 * (1 + 1e-4));
  EXPECT_LT(bound_worst, free_worst);
  const auto [pulled_drift, pulled_worst] = run(50, 0);
  EXPECT_LT(pulled_drift, free_drift);
  EXPECT_GT(pulled_drift, 0);
}

// Rehearsal: every n-th step also takes a rendered window's supervised loss. Steps that fit a
// depth to windows with shifted sources (wrong depth for the scene) raise the error of the
// scene's true depth; with rehearsal on the same domain they raise it less.
TEST_F(OnlineAdapterTest, RehearsalOnRenderedWindowsKeepsThePriorsDepth) {
  const TrainingExample shifted = ShiftedWindow();
  // A window of the scene with its exact depth, to score the weights.
  const std::vector<Frame> frames = test::RenderFrames("indoor-room", 10, 160, 128);
  MultiViewSample s;
  for (size_t i : {5, 3, 7}) {
    ViewData v;
    v.id = static_cast<int>(i);
    v.image = frames[i].image;
    v.camera = frames[i].camera;
    v.T_world_cam = frames[i].T_world_cam;
    s.views.push_back(v);
  }
  s.depth_gt = frames[5].depth_gt;
  s.mask_gt = frames[5].depth_gt > 0;
  s.depth_hypotheses = SampleDepthHypotheses(info_.config.depth_min, info_.config.depth_max,
                                             info_.config.num_depths, info_.config.depth_sampling);
  s.depth_min = s.depth_hypotheses.front();
  s.depth_max = s.depth_hypotheses.back();
  const auto abs_rel = [&](AdaptiveMvsNetImpl& m) {
    m.eval();
    torch::NoGradGuard no_grad;
    const MvsOutput out = m.forward(SampleToInput(s, -1, torch::kCPU));
    auto [gt, mask] = GroundTruthOnDepthGrid(s, out.depth.size(1), out.depth.size(2), torch::kCPU);
    const torch::Tensor valid = (mask > 0.5) & (gt > 0);
    return ((out.depth - gt).abs() / gt.clamp_min(1e-6)).masked_select(valid).mean().item<double>();
  };
  const double start = abs_rel(**model_);
  const auto run = [&](int every) {
    OnlineAdapterConfig c = UnguardedConfig();
    c.lr = 3e-4;
    c.divergence_factor = 1e9;
    c.rehearsal_every = every;
    c.rehearsal_windows = 3;
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    for (int i = 0; i < 3; ++i) a.AddWindow(shifted);
    for (int i = 0; i < 8; ++i) EXPECT_TRUE(a.StepOnce());
    const AdaptationStats st = a.stats();
    EXPECT_EQ(st.rollbacks, 0) << st.last_event;
    EXPECT_EQ(st.rehearsal_steps, every > 0 ? 8 / every : 0);
    if (every > 0) EXPECT_TRUE(std::isfinite(st.rehearsal_loss) && st.rehearsal_loss > 0);
    const fs::path path = fs::path(test::MakeScratchDir("amvs_rehearsal")) / "rehearsal.pt";
    a.SaveWeights(path.string());
    AdaptiveMvsNet saved = LoadCheckpoint(path.string(), torch::kCPU);
    fs::remove_all(path.parent_path());
    return abs_rel(*saved);
  };
  const double without = run(0);
  const double with = run(1);
  std::cout << "AbsRel on the scene's window: start " << start << ", after the steps " << without
            << ", with rehearsal " << with << "\n";
  ASSERT_GT(without, start) << "the shifted windows must damage the depth for this to test";
  EXPECT_LT(with, without) << "start " << start << ", without " << without << ", with " << with;
  OnlineAdapterConfig bad = Config();
  bad.rehearsal_domain = "moon";
  EXPECT_THROW(bad.Validate(), InputError);
}

// holdout_old: part of the held-out set keeps a sample of the windows the newest ones pushed
// out, so a check still sees views from the start of the run.
TEST_F(OnlineAdapterTest, HeldOutSetKeepsASampleOfOlderWindows) {
  OnlineAdapterConfig c = GuardConfig();
  c.holdout_every = 2;
  c.holdout_size = 4;
  c.holdout_old = 2;
  OnlineAdapter a(c, **model_, info_, torch::kCPU);
  for (int i = 0; i < 40; ++i) {
    TrainingExample w = windows_->at(i % windows_->size());
    w.name = "w" + std::to_string(i);
    a.AddWindow(w);  // w1, w3, ... are held out
  }
  const std::vector<std::string> names = a.holdout_names();
  ASSERT_EQ(names.size(), 4u);
  EXPECT_EQ(a.stats().holdout_windows, 4);
  EXPECT_EQ(names[2], "w37");
  EXPECT_EQ(names[3], "w39");
  EXPECT_NE(names[0], names[1]);
  for (int i : {0, 1}) {
    const int n = std::stoi(names[i].substr(1));
    EXPECT_LT(n, 37) << names[i];
    EXPECT_EQ(n % 2, 1) << names[i] << " was held out";
  }
  // Without it, the newest four.
  c.holdout_old = 0;
  OnlineAdapter b(c, **model_, info_, torch::kCPU);
  for (int i = 0; i < 40; ++i) {
    TrainingExample w = windows_->at(i % windows_->size());
    w.name = "w" + std::to_string(i);
    b.AddWindow(w);
  }
  EXPECT_EQ(b.holdout_names(), (std::vector<std::string>{"w33", "w35", "w37", "w39"}));
  c.holdout_old = 4;
  EXPECT_THROW(c.Validate(), InputError);
}

// step_windows = 2: a step's L_self is the mean over the newest window and one other from the
// buffer (here the only other one); 1: one window's.
TEST_F(OnlineAdapterTest, AStepAveragesTheNewestWindowWithAReplayedOne) {
  std::vector<double> single;
  {
    AdaptiveMvsNetImpl& m = **model_;
    m.eval();  // = the candidate's mode: BatchNorm frozen, tau frozen, nothing else differs
    torch::NoGradGuard no_grad;
    for (int i = 0; i < 2; ++i) {
      single.push_back(
          SelfSupervisedObjective(m, windows_->at(i), Config().loss).total.item<double>());
    }
  }
  ASSERT_GT(std::fabs(single[0] - single[1]), 1e-3 * single[0]) << "the windows must differ";
  for (int b : {1, 2}) {
    OnlineAdapterConfig c = Config();
    c.step_windows = b;
    c.holdout_every = 1000;  // both windows go to the replay buffer
    c.guard = false;
    OnlineAdapter a(c, **model_, info_, torch::kCPU);
    a.AddWindow(windows_->at(0));
    a.AddWindow(windows_->at(1));  // the newest
    ASSERT_TRUE(a.StepOnce());
    const double loss = a.stats().loss;
    if (b == 2) {
      EXPECT_NEAR(loss, 0.5 * (single[0] + single[1]), 1e-4 * single[0]);
    } else {
      EXPECT_TRUE(std::fabs(loss - single[0]) < 1e-4 * single[0] ||
                  std::fabs(loss - single[1]) < 1e-4 * single[1])
          << loss << " vs " << single[0] << " / " << single[1];
    }
  }
  OnlineAdapterConfig bad = Config();
  bad.step_windows = bad.replay_size + 1;
  EXPECT_THROW(OnlineAdapter(bad, **model_, info_, torch::kCPU), InputError);
  bad = Config();
  bad.min_parallax_deg = -1;
  EXPECT_THROW(OnlineAdapter(bad, **model_, info_, torch::kCPU), InputError);
}

// The inference side swaps weights while the adapter publishes new ones: every forward pass
// must be the one of exactly the weight set it reports, bit for bit.
// A continuous budget steps without any grant, no faster than its rate limit; grants change
// nothing then.
TEST_F(OnlineAdapterTest, ContinuousBudgetStepsWithoutGrantsWithinItsRate) {
  OnlineAdapterConfig c = Config();
  c.budget = "continuous";
  c.max_steps_per_second = 2;
  c.guard = false;
  c.threads = 1;
  c.nice = 0;
  OnlineAdapter a(c, **model_, info_, torch::kCPU);
  a.Grant(5, /*block=*/false);  // nothing to grant
  EXPECT_EQ(a.stats().pending_steps, 0);
  a.Start();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(a.stats().steps, 0) << "no window yet: no step";
  const auto t0 = std::chrono::steady_clock::now();
  a.AddWindow(windows_->at(0));
  a.AddWindow(windows_->at(1));
  // Steps come by themselves (a loaded machine may take a while for the first).
  for (int i = 0; i < 600 && a.stats().steps < 2; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  a.Stop();
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const AdaptationStats s = a.stats();
  EXPECT_GE(s.steps, 2);
  // At most one step per 0.5 s, plus the one that may start at once.
  EXPECT_LE(s.steps + s.rollbacks, static_cast<int64_t>(elapsed * 2) + 1) << elapsed << " s";
  EXPECT_EQ(s.dropped_steps, 0);
  EXPECT_EQ(s.window_width, windows_->at(0).input.images.size(-1));

  OnlineAdapterConfig bad = Config();
  bad.budget = "always";
  EXPECT_THROW(OnlineAdapter(bad, **model_, info_, torch::kCPU), InputError);
  bad = Config();
  bad.max_input_width = 16;
  EXPECT_THROW(OnlineAdapter(bad, **model_, info_, torch::kCPU), InputError);
}

TEST_F(OnlineAdapterTest, WeightSwapWhileInferenceRunsNeverTears) {
  OnlineAdapterConfig c = Config();
  c.guard = false;
  c.validate_every = 1;
  c.lr = 1e-3;
  c.threads = 1;
  c.max_pending_steps = 8;
  // Steps must run while this thread infers: the default nice 19 would leave the adapter
  // almost no CPU time beside a busy reader on a loaded machine.
  c.nice = 0;
  OnlineAdapter a(c, **model_, info_, torch::kCPU);
  for (int i = 0; i < 4; ++i) a.AddWindow(windows_->at(i));
  a.Start();
  a.Grant(6, /*block=*/false);
  const MvsInput input = windows_->at(5).input;
  AdaptiveMvsNet reader = AdaptiveMvsNet(info_.config);
  reader->eval();
  struct Record {
    std::shared_ptr<const WeightSet> weights;
    torch::Tensor depth;
  };
  std::vector<Record> records;
  int64_t loaded = -1;
  at::set_num_threads(1);
  for (int i = 0; i < 40 && (records.empty() || records.back().weights->version < 6); ++i) {
    const auto w = a.serving();
    if (w->version != loaded) {
      LoadWeights(*w, *reader);
      loaded = w->version;
    }
    c10::InferenceMode guard;
    records.push_back({w, reader->forward(input).depth.clone()});
  }
  a.WaitIdle();
  a.Stop();
  at::set_num_threads(2);
  ASSERT_GT(a.stats().accepted_updates, 0);
  std::set<int64_t> versions;
  for (const auto& r : records) versions.insert(r.weights->version);
  EXPECT_GE(versions.size(), 2u) << "the reader saw more than one weight set";
  at::set_num_threads(1);
  for (const auto& r : records) {
    AdaptiveMvsNet check = AdaptiveMvsNet(info_.config);
    check->eval();
    LoadWeights(*r.weights, *check);
    c10::InferenceMode guard;
    EXPECT_TRUE(torch::equal(check->forward(input).depth, r.depth))
        << "output of version " << r.weights->version << " differs from its weights";
  }
  at::set_num_threads(2);
}

TEST(WorkerThreadTest, NiceRaisesOnlyTheCallingThreadsNiceValue) {
  const auto own_nice = [] {
    return ::getpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)));
  };
  const int main_before = own_nice();
  int before = 0, after = 0;
  std::string error = "not run";
  std::thread worker([&] {
    before = own_nice();
    error = NiceCallingThread(3);
    after = own_nice();
  });
  worker.join();
  EXPECT_EQ(error, "");
  EXPECT_EQ(after, std::min(before + 3, 19));
  EXPECT_EQ(own_nice(), main_before) << "the calling process's other threads keep their priority";
  EXPECT_EQ(NiceCallingThread(0), "");
  EXPECT_EQ(own_nice(), main_before);
  // No stream on the CPU; synchronising there is a no-op.
  const WorkerStream cpu(torch::kCPU);
  EXPECT_FALSE(cpu.active());
  SynchronizeCurrentStream(torch::kCPU);
}

}  // namespace
}  // namespace adaptive_mvs
