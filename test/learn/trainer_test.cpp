#include "adaptive_mvs/learn/trainer.h"

#include <ATen/Parallel.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <utility>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/train_config.h"
#include "adaptive_mvs/learn/training_data.h"
#include "adaptive_mvs/loss/image_losses.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"
#include "config_names.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

namespace fs = std::filesystem;

// One small rendered scan with exact ground truth, shared by the tests of this file.
class TrainerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    at::set_num_threads(1);  // bit-exact comparisons need a fixed reduction order
    root_ = new fs::path(test::MakeScratchDir("amvs_trainer_test"));
    scan_ =
        new std::string(test::ExportSmallScan({"object-turntable", 8, 96, 64}, root_->string()));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete root_;
    delete scan_;
  }

  static TrainConfig SmallConfig(TrainMode mode) {
    TrainConfig c;
    c.mode = mode;
    c.width = 96;
    c.height = 64;
    c.num_depths = 16;
    c.depth_sampling = "uniform_depth";
    c.val_every = 0;
    c.checkpoint_every = 0;
    c.log_every = 1000;
    c.val_samples = 4;
    c.threads = 1;
    return c;
  }

  std::string RunDir() const {
    return (*root_ / ::testing::UnitTest::GetInstance()->current_test_info()->name()).string();
  }

  static AdaptiveMvsNet FreshModel(const TrainConfig& c, uint64_t seed = 5) {
    torch::manual_seed(seed);
    MvsNetConfig net;
    net.num_depths = c.num_depths;
    net.input_width = c.width;
    net.input_height = c.height;
    return AdaptiveMvsNet(net);
  }

  static std::map<std::string, torch::Tensor> Snapshot(AdaptiveMvsNetImpl& m) {
    std::map<std::string, torch::Tensor> out;
    for (const auto& p : m.named_parameters(true)) out[p.key()] = p.value().detach().clone();
    return out;
  }

  // Runs `c` (4 iterations) straight through in RunDir()_straight, and as 2 iterations then
  // a resume to 4 in RunDir(); the two must end with the same weights, bit for bit.
  std::pair<std::unique_ptr<Trainer>, std::unique_ptr<Trainer>> RunStraightAndResumed(
      const TrainConfig& c, TrainingData* data) const {
    auto straight =
        std::make_unique<Trainer>(c, FreshModel(c), data, nullptr, RunDir() + "_straight", "test");
    straight->Run();
    TrainConfig half = c;
    half.iterations = c.iterations / 2;
    {
      Trainer first(half, FreshModel(c), data, nullptr, RunDir(), "test");
      first.Run();
    }
    auto resumed =
        std::make_unique<Trainer>(c, FreshModel(c, /*seed=*/99), data, nullptr, RunDir(), "test");
    resumed->Resume();
    EXPECT_EQ(resumed->step(), half.iterations);
    resumed->Run();
    const auto a = Snapshot(*straight->model()), b = Snapshot(*resumed->model());
    for (const auto& [name, t] : a) EXPECT_TRUE(torch::equal(t, b.at(name))) << name;
    return {std::move(straight), std::move(resumed)};
  }

  static fs::path* root_;
  static std::string* scan_;
};
fs::path* TrainerTest::root_ = nullptr;
std::string* TrainerTest::scan_ = nullptr;

TEST_F(TrainerTest, FewSupervisedStepsReduceDepthErrorMarkedly) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  c.iterations = 60;
  c.lr = 2e-3;
  TrainingData data({*scan_}, c, torch::kCPU);
  Trainer trainer(c, FreshModel(c), &data, &data, RunDir(), "test");
  const ValidationResult before = trainer.Validate();
  const ValidationResult after = trainer.Run();
  std::printf("supervised, 60 steps on one scan: AbsRel %.4f -> %.4f, MAE %.4f -> %.4f\n",
              before.abs_rel, after.abs_rel, before.mae, after.mae);
  EXPECT_LT(after.abs_rel, 0.6 * before.abs_rel);
  EXPECT_LT(after.mae, 0.6 * before.mae);
  for (const char* f : {"train.csv", "val.csv", "model_last.pt", "model_best.pt", "train_state.pt",
                        "summary.json", "config.yaml"}) {
    EXPECT_TRUE(fs::exists(fs::path(RunDir()) / f)) << f;
  }
}

// Crops keep the geometry: the window's pixels, the intrinsics moved with it, the ground truth
// of both grids on the same pixels.
TEST_F(TrainerTest, CropExampleKeepsImagesIntrinsicsAndGroundTruthAligned) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  TrainingData data({*scan_}, c, torch::kCPU);
  const TrainingExample full = data.Get(0);
  ASSERT_TRUE(full.depth_gt.defined());
  TrainingExample crop = data.Get(0);
  CropExample(&crop, 16, 8, 64, 32);
  ASSERT_EQ(crop.input.images.size(3), 32);
  ASSERT_EQ(crop.input.images.size(4), 64);
  EXPECT_TRUE(torch::equal(crop.input.images, full.input.images.slice(3, 8, 40).slice(4, 16, 80)));
  const torch::Tensor dk = full.input.intrinsics - crop.input.intrinsics;  // [1,V,3,3]
  EXPECT_TRUE(torch::allclose(dk.select(-1, 2).select(-1, 0),
                              torch::full_like(dk.select(-1, 2).select(-1, 0), 16.0)));
  EXPECT_TRUE(torch::allclose(dk.select(-1, 2).select(-1, 1),
                              torch::full_like(dk.select(-1, 2).select(-1, 1), 8.0)));
  EXPECT_EQ(dk.select(-1, 0).abs().max().item<double>(), 0.0);
  // The cached example is untouched.
  EXPECT_TRUE(torch::equal(data.Get(0).input.intrinsics, full.input.intrinsics));
  ASSERT_EQ(crop.depth_gt.size(1), 8);
  ASSERT_EQ(crop.depth_gt.size(2), 16);
  EXPECT_TRUE(torch::equal(crop.depth_gt, full.depth_gt.slice(1, 2, 10).slice(2, 4, 20)));
  EXPECT_TRUE(torch::equal(crop.mask_gt, full.mask_gt.slice(1, 2, 10).slice(2, 4, 20)));
  EXPECT_TRUE(torch::equal(crop.depth_gt_fine, full.depth_gt_fine.slice(1, 4, 20).slice(2, 8, 40)));
  TrainingExample off = data.Get(0);
  EXPECT_THROW(CropExample(&off, 4, 0, 64, 32), std::invalid_argument);   // off the lattice
  EXPECT_THROW(CropExample(&off, 40, 0, 64, 32), std::invalid_argument);  // past the edge
}

TEST_F(TrainerTest, WidenDepthRangeWidensBothEndsInsideTheOuterRange) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  TrainingData data({*scan_}, c, torch::kCPU);
  TrainingExample ex = data.Get(1);
  const int64_t d = ex.input.depth_values.size(1);
  const double lo = ex.input.depth_values[0][0].item<double>();
  const double hi = ex.input.depth_values[0][d - 1].item<double>();
  WidenDepthRange(&ex, 2.0, 1.5, DepthSampling::kUniformDepth);
  ASSERT_EQ(ex.input.depth_values.size(1), d);
  EXPECT_NEAR(ex.input.depth_values[0][0].item<double>(), lo / 2, 1e-5);
  EXPECT_NEAR(ex.input.depth_values[0][d - 1].item<double>(), hi * 1.5, 1e-5);
  const torch::Tensor steps = ex.input.depth_values.diff(1, 1);
  EXPECT_GT(steps.min().item<double>(), 0);
  EXPECT_NEAR(steps.max().item<double>(), steps.min().item<double>(), 1e-4);   // still uniform
  EXPECT_NEAR(data.Get(1).input.depth_values[0][0].item<double>(), lo, 1e-6);  // cache intact
  TrainingExample clipped = data.Get(1);
  WidenDepthRange(&clipped, 10.0, 10.0, DepthSampling::kUniformInverseDepth, 0.8 * lo, 1.1 * hi);
  EXPECT_NEAR(clipped.input.depth_values[0][0].item<double>(), 0.8 * lo, 1e-5);
  EXPECT_NEAR(clipped.input.depth_values[0][d - 1].item<double>(), 1.1 * hi, 1e-4);
}

// per_sample_range: each sample keeps its own range, clipped to depth_min..depth_max.
TEST_F(TrainerTest, PerSampleRangeKeepsTheDataRangeInsideTheOuterOne) {
  TrainConfig data_range = SmallConfig(TrainMode::kSupervised);
  TrainingData own({*scan_}, data_range, torch::kCPU);
  const torch::Tensor v = own.Get(2).input.depth_values;
  const double lo = v[0][0].item<double>(), hi = v[0][v.size(1) - 1].item<double>();
  TrainConfig c = data_range;
  c.per_sample_range = true;
  c.depth_min = 0.1;
  c.depth_max = 0.5 * (lo + hi);  // cuts the far end
  c.Validate();
  TrainingData clipped({*scan_}, c, torch::kCPU);
  const torch::Tensor w = clipped.Get(2).input.depth_values;
  EXPECT_NEAR(w[0][0].item<double>(), lo, 1e-5);
  EXPECT_NEAR(w[0][w.size(1) - 1].item<double>(), c.depth_max, 1e-5);
  TrainConfig fixed = c;
  fixed.per_sample_range = false;  // the same numbers as a fixed range
  TrainingData all({*scan_}, fixed, torch::kCPU);
  EXPECT_NEAR(all.Get(2).input.depth_values[0][0].item<double>(), 0.1, 1e-6);
  TrainConfig bad = data_range;
  bad.per_sample_range = true;  // no outer range given
  EXPECT_THROW(bad.Validate(), InputError);
  bad = data_range;
  bad.range_jitter = 0.5;
  EXPECT_THROW(bad.Validate(), InputError);
  bad = data_range;
  bad.crop_width = 128;  // wider than the 96x64 images
  bad.crop_height = 32;
  EXPECT_THROW(bad.Validate(), InputError);
}

// Random crops and widened ranges still train: the whole-image validation error falls.
TEST_F(TrainerTest, CroppedJitteredStepsStillTrain) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  c.iterations = 60;
  c.lr = 2e-3;
  c.crop_width = 64;
  c.crop_height = 32;
  c.range_jitter = 1.5;
  TrainingData data({*scan_}, c, torch::kCPU);
  Trainer trainer(c, FreshModel(c), &data, &data, RunDir(), "test");
  const ValidationResult before = trainer.Validate();
  const ValidationResult after = trainer.Run();
  std::printf("64x32 crops, range jitter 1.5, 60 steps: AbsRel %.4f -> %.4f\n", before.abs_rel,
              after.abs_rel);
  EXPECT_LT(after.abs_rel, 0.75 * before.abs_rel);
}

// The refinement trains with the rest: L_sup on both grids; validation on the refined depth,
// the coarse one reported beside it.
TEST_F(TrainerTest, SupervisedStepsTrainTheRefinement) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  c.iterations = 30;
  c.lr = 2e-3;
  c.refine = true;
  TrainingData data({*scan_}, c, torch::kCPU);
  const TrainingExample ex = data.Get(0);
  ASSERT_TRUE(ex.depth_gt_fine.defined());
  EXPECT_EQ(ex.depth_gt_fine.sizes(), (at::IntArrayRef{1, 32, 48}));  // 1/2 of 96x64
  torch::manual_seed(5);
  MvsNetConfig net;
  net.num_depths = c.num_depths;
  net.input_width = c.width;
  net.input_height = c.height;
  net.refine = true;
  Trainer trainer(c, AdaptiveMvsNet(net), &data, &data, RunDir(), "test");
  const ValidationResult before = trainer.Validate();
  const ValidationResult after = trainer.Run();
  std::printf(
      "supervised with refinement, 30 steps: refined MAE %.4f -> %.4f, coarse MAE %.4f -> "
      "%.4f\n",
      before.mae, after.mae, before.coarse_mae, after.coarse_mae);
  ASSERT_TRUE(std::isfinite(before.coarse_mae) && std::isfinite(after.coarse_mae));
  EXPECT_LT(after.mae, 0.7 * before.mae);
  EXPECT_LT(after.coarse_mae, before.coarse_mae);
  // The refinement moved away from its zero start.
  EXPECT_GT(trainer.model()->refine->residual->weight.abs().max().item<float>(), 0.0f);
  std::ifstream val(fs::path(RunDir()) / "val.csv");
  std::string header;
  std::getline(val, header);
  EXPECT_NE(header.find("coarse_mae"), std::string::npos) << header;
}

// theta is only changed by the outer optimiser: with a vanishing outer rate nothing moves, even
// though the inner loop took k SGD steps with a large alpha on its copy.
TEST_F(TrainerTest, InnerLoopNeverModifiesTheta) {
  TrainConfig c = SmallConfig(TrainMode::kMeta);
  c.meta_alpha = 1e-2;
  c.meta_outer_every = 2;
  c.optimizer = "sgd";
  c.lr = 1e-30;  // the update is far below float resolution of every weight
  c.grad_clip = 0;
  TrainingData data({*scan_}, c, torch::kCPU);
  Trainer trainer(c, FreshModel(c), &data, nullptr, RunDir(), "test");
  const auto before = Snapshot(*trainer.model());
  const StepStats s = trainer.Step();
  ASSERT_FALSE(s.skipped) << s.message;
  EXPECT_GT(s.grad_norm, 0.0);
  for (const auto& [name, t] : Snapshot(*trainer.model())) {
    // The outer step moves by 1e-30 * g; an inner step would move by about 1e-2 * g.
    EXPECT_TRUE(torch::allclose(t, before.at(name), /*rtol=*/0, /*atol=*/1e-20))
        << name << " changed by " << (t - before.at(name)).abs().max().item<double>();
  }
}

// f(theta) = L_sup(theta'_k(theta)) on the outer example. One meta-iteration with plain SGD
// (rate eta; the first SGD step with momentum moves by eta * g) must lower f by about the first-
// order estimate eta * |g|^2, where g is the first-order meta-gradient it applied.
TEST_F(TrainerTest, MetaIterationLowersAdaptedSupervisedLoss) {
  TrainConfig c = SmallConfig(TrainMode::kMeta);
  c.meta_k = 2;
  c.meta_alpha = 1e-3;
  c.optimizer = "sgd";
  c.lr = 5e-5;
  c.grad_clip = 0;
  c.lr_schedule = "constant";
  // Inner and outer examples alternate; the probes below share the seed, so their first step
  // draws the same task as the first step here.
  c.meta_outer_every = 2;
  TrainingData data({*scan_}, c, torch::kCPU);
  ASSERT_GE(data.size(), 2u);
  Trainer trainer(c, FreshModel(c), &data, nullptr, RunDir(), "test");
  const auto theta_0 = Snapshot(*trainer.model());
  const StepStats first = trainer.Step();  // f(theta_0) and g
  ASSERT_FALSE(first.skipped) << first.message;
  const auto theta_1 = Snapshot(*trainer.model());
  // Re-evaluate f at theta_1 on the same task: a trainer whose rate is ~0 reports f and leaves
  // theta_1 as it is, and draws the same task (same seed).
  TrainConfig probe_config = c;
  probe_config.lr = 1e-30;
  AdaptiveMvsNet probe_model = FreshModel(c);
  {
    torch::NoGradGuard no_grad;
    for (auto& p : probe_model->named_parameters(true)) p.value().copy_(theta_1.at(p.key()));
  }
  Trainer probe(probe_config, probe_model, &data, nullptr, RunDir() + "_probe", "test");
  const StepStats second = probe.Step();
  // And f at theta_0 through the same probe path (guards against sampling differences).
  AdaptiveMvsNet probe0_model = FreshModel(c);
  Trainer probe0(probe_config, probe0_model, &data, nullptr, RunDir() + "_probe0", "test");
  const StepStats zeroth = probe0.Step();
  EXPECT_DOUBLE_EQ(zeroth.sup, first.sup);
  const double decrease = zeroth.sup - second.sup;
  // g restricted to the depth network: tau's part comes from L_self and reaches f only through
  // the inner steps (second order), so it does not enter the first-order estimate.
  double g2 = 0;
  for (const auto& [name, t] : theta_1) {
    if (IsConfidenceParameter(name)) continue;
    g2 += ((theta_0.at(name) - t) / c.lr).pow(2).sum().item<double>();
  }
  const double predicted = c.lr * g2;
  std::printf("meta-iteration: f %.6f -> %.6f, decrease %.3g, first-order estimate %.3g\n",
              zeroth.sup, second.sup, decrease, predicted);
  EXPECT_GT(decrease, 0.0);
  EXPECT_GT(decrease, 0.3 * predicted);
  EXPECT_LT(decrease, 3.0 * predicted);
}

// Meta-SGD: with rates at alpha, a meta-iteration is the plain one; its Adam step moves each
// log rate by about meta_rate_lr against the first-order meta-gradient of the rate, and on the
// same task the adapted copy's L_sup is lower at the moved rates and higher at the rates
// moved the other way. theta is held still (outer rate 1e-30) so that only the rates differ.
TEST_F(TrainerTest, LearnedInnerRatesMoveDownTheAdaptedSupervisedLoss) {
  TrainConfig c = SmallConfig(TrainMode::kMeta);
  c.meta_k = 2;
  c.meta_alpha = 1e-2;
  c.optimizer = "sgd";
  c.lr = 1e-30;
  c.grad_clip = 0;
  c.lr_schedule = "constant";
  c.meta_outer_every = 2;
  TrainingData data({*scan_}, c, torch::kCPU);
  Trainer plain(c, FreshModel(c), &data, nullptr, RunDir() + "_plain", "test");
  const StepStats plain_step = plain.Step();
  ASSERT_FALSE(plain_step.skipped) << plain_step.message;
  EXPECT_TRUE(plain.InnerRates().empty());

  c.meta_learn_rates = true;
  c.meta_rate_lr = 0.2;
  c.meta_rate_range = 10;
  Trainer learned(c, FreshModel(c), &data, nullptr, RunDir(), "test");
  const StepStats first = learned.Step();
  ASSERT_FALSE(first.skipped) << first.message;
  EXPECT_DOUBLE_EQ(first.sup, plain_step.sup);  // the same inner loop at alpha
  const std::map<std::string, double> moved = learned.InnerRates();
  ASSERT_FALSE(moved.empty());
  std::map<std::string, double> mirrored;
  int up = 0, down = 0;
  for (const auto& [name, rate] : moved) {
    const double log_change = std::log(rate / c.meta_alpha);
    EXPECT_LE(std::abs(log_change), c.meta_rate_lr * 1.001) << name;
    up += log_change > 0.5 * c.meta_rate_lr;
    down += log_change < -0.5 * c.meta_rate_lr;
    mirrored[name] = c.meta_alpha * c.meta_alpha / rate;
  }
  EXPECT_GT(up + down, static_cast<int>(moved.size()) / 2) << "most rates had a gradient";

  // f(rates) on the same task: trainers of the same seed draw it, their rates nearly fixed.
  auto adapted_loss = [&](const std::map<std::string, double>& rates, const std::string& dir) {
    TrainConfig probe_config = c;
    probe_config.meta_rate_lr = 1e-30;
    Trainer probe(probe_config, FreshModel(c), &data, nullptr, RunDir() + dir, "test");
    EXPECT_EQ(probe.SetInnerRates(rates, "test"), rates.size());
    const StepStats s = probe.Step();
    EXPECT_FALSE(s.skipped) << s.message;
    return s.sup;
  };
  const double at_moved = adapted_loss(moved, "_moved");
  const double at_mirrored = adapted_loss(mirrored, "_mirrored");
  std::printf(
      "adapted L_sup: rates at alpha %.6f, moved %.6f, moved the other way %.6f "
      "(%d rates up, %d down)\n",
      first.sup, at_moved, at_mirrored, up, down);
  EXPECT_LT(at_moved, first.sup);
  EXPECT_GT(at_mirrored, first.sup);
}

TEST_F(TrainerTest, LearnedInnerRatesAreSavedLoggedResumedAndCarried) {
  TrainConfig c = SmallConfig(TrainMode::kMeta);
  c.meta_k = 2;
  c.meta_alpha = 1e-3;
  c.meta_outer_every = 2;
  c.meta_learn_rates = true;
  c.meta_rate_lr = 0.05;
  c.iterations = 4;
  c.log_every = 1;
  TrainingData data({*scan_}, c, torch::kCPU);
  const auto [straight_run, resumed_run] = RunStraightAndResumed(c, &data);
  Trainer& straight = *straight_run;
  Trainer& resumed = *resumed_run;
  EXPECT_EQ(resumed.InnerRates(), straight.InnerRates());
  // In the checkpoint, for every tensor the inner loop adapts (tau included: meta trains it).
  const CheckpointInfo info = ReadCheckpointInfo(RunDir() + "/model_last.pt");
  EXPECT_EQ(info.inner_rates, resumed.InnerRates());
  EXPECT_EQ(info.inner_rates.size(), resumed.model()->named_parameters(true).size());
  int moved = 0;
  for (const auto& [name, rate] : info.inner_rates) {
    moved += std::abs(std::log(rate / c.meta_alpha)) > 0.5 * c.meta_rate_lr;
  }
  EXPECT_GT(moved, static_cast<int>(info.inner_rates.size()) / 2);
  // inner_rates.csv: a header naming the tensors, one row per logged step (the resume dropped
  // nothing and repeated nothing).
  std::ifstream csv(RunDir() + "/inner_rates.csv");
  std::string header, line;
  ASSERT_TRUE(std::getline(csv, header));
  EXPECT_NE(header.find(",feature.conv0.conv.weight"), std::string::npos) << header;
  std::vector<std::string> steps;
  while (std::getline(csv, line)) steps.push_back(line.substr(0, line.find(',')));
  EXPECT_EQ(steps, (std::vector<std::string>{"1", "2", "3", "4"}));

  // Its state does not resume into a run that would drop the learned rates.
  TrainConfig without = c;
  without.meta_learn_rates = false;
  Trainer dropping(without, FreshModel(c), &data, nullptr, RunDir(), "test");
  try {
    dropping.Resume();
    FAIL() << "resumed learned rates into a run without them";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--meta-learn-rates true"), std::string::npos) << e.what();
  }
  // A run that does not learn rates carries its start weights' rates into its checkpoints.
  TrainConfig sup = SmallConfig(TrainMode::kSupervised);
  sup.iterations = 1;
  Trainer carrier(sup, FreshModel(sup), &data, nullptr, RunDir() + "_carried", "test");
  EXPECT_EQ(carrier.SetInnerRates(info.inner_rates, "test"), info.inner_rates.size());
  carrier.Run();
  EXPECT_EQ(ReadCheckpointInfo(RunDir() + "_carried/model_last.pt").inner_rates, info.inner_rates);
  try {
    carrier.SetInnerRates({{"feature.conv0.conv.weight", 1.0}}, "start.pt");
    FAIL() << "a rate of 0 was taken";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("start.pt"), std::string::npos) << e.what();
  }
}

TEST_F(TrainerTest, FinetuneKeepsTauFrozenAndMovesDepthWeights) {
  TrainConfig c = SmallConfig(TrainMode::kFinetune);
  c.iterations = 3;
  c.lr = 1e-3;
  TrainingData data({*scan_}, c, torch::kCPU);
  Trainer trainer(c, FreshModel(c), &data, nullptr, RunDir(), "test");
  const auto before = Snapshot(*trainer.model());
  trainer.Run();
  int moved = 0;
  for (const auto& [name, t] : Snapshot(*trainer.model())) {
    if (IsConfidenceParameter(name)) {
      EXPECT_TRUE(torch::equal(t, before.at(name))) << name << " changed while frozen";
    } else {
      moved += !torch::equal(t, before.at(name));
    }
  }
  EXPECT_GT(moved, 10);
}

TEST_F(TrainerTest, ConfidenceOnlyMovesTauAloneAndKeepsTheDepthBatchNormStatistics) {
  TrainConfig c = SmallConfig(TrainMode::kSelfSupervised);
  c.confidence_only = true;
  c.iterations = 3;
  c.lr = 1e-3;
  TrainingData data({*scan_}, c, torch::kCPU);
  Trainer trainer(c, FreshModel(c), &data, nullptr, RunDir(), "test");
  const auto before = Snapshot(*trainer.model());
  std::map<std::string, torch::Tensor> buffers_before;
  for (const auto& b : trainer.model()->named_buffers(true)) {
    buffers_before[b.key()] = b.value().clone();
  }
  trainer.Run();
  int tau_moved = 0, depth_params = 0;
  for (const auto& [name, t] : Snapshot(*trainer.model())) {
    if (IsConfidenceParameter(name)) {
      tau_moved += !torch::equal(t, before.at(name));
    } else {
      ++depth_params;
      EXPECT_TRUE(torch::equal(t, before.at(name))) << name << " changed with confidence_only";
    }
  }
  EXPECT_GT(tau_moved, 2);
  EXPECT_GT(depth_params, 10);
  int tau_stats_moved = 0;
  for (const auto& b : trainer.model()->named_buffers(true)) {
    if (b.key().rfind("confidence.", 0) == 0) {
      tau_stats_moved += !torch::equal(b.value(), buffers_before.at(b.key()));
    } else {
      EXPECT_TRUE(torch::equal(b.value(), buffers_before.at(b.key())))
          << b.key() << " (a depth-network statistic) changed with confidence_only";
    }
  }
  EXPECT_GT(tau_stats_moved, 0) << "tau's own BatchNorm should still train";

  TrainConfig bad = SmallConfig(TrainMode::kSupervised);
  bad.confidence_only = true;
  try {
    bad.Validate();
    FAIL() << "confidence_only accepted in mode sup";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("mode self"), std::string::npos) << e.what();
  }
}

TEST_F(TrainerTest, ResumeContinuesBitExact) {
  TrainConfig c = SmallConfig(TrainMode::kSelfSupervised);
  c.iterations = 4;
  c.lr = 1e-3;
  TrainingData data({*scan_}, c, torch::kCPU);
  RunStraightAndResumed(c, &data);
}

TEST_F(TrainerTest, ResumeRefusesAnotherMode) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  c.iterations = 1;
  TrainingData data({*scan_}, c, torch::kCPU);
  {
    Trainer t(c, FreshModel(c), &data, nullptr, RunDir(), "test");
    t.Run();
  }
  TrainConfig other = c;
  other.mode = TrainMode::kSelfSupervised;
  Trainer t(other, FreshModel(c), &data, nullptr, RunDir(), "test");
  try {
    t.Resume();
    FAIL() << "resumed a sup state in self mode";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'sup' run"), std::string::npos) << e.what();
  }
}

// weight= makes a source's samples (and meta tasks) come up that much more often.
TEST_F(TrainerTest, SourceWeightsSetHowOftenSamplesAreDrawn) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  TrainingData plain({*scan_, *scan_}, c, torch::kCPU);
  EXPECT_FALSE(plain.weighted());
  TrainingData data({*scan_, *scan_ + ",weight=9"}, c, torch::kCPU);
  ASSERT_TRUE(data.weighted());
  ASSERT_EQ(data.num_datasets(), 2u);
  EXPECT_DOUBLE_EQ(data.dataset_weight(1), 9.0);
  int second = 0;
  const int draws = 10000;
  for (int k = 0; k < draws; ++k)
    second += data.dataset_of(data.WeightedSample((k + 0.5) / draws)) == 1;
  EXPECT_NEAR(second / static_cast<double>(draws), 0.9, 0.01);
  EXPECT_THROW(TrainingData({*scan_ + ",weight=0"}, c, torch::kCPU), InputError);
  EXPECT_THROW(TrainingData({*scan_ + ",weight=-2"}, c, torch::kCPU), InputError);
  // The trainer draws by them, and a run on weighted data repeats exactly.
  c.iterations = 3;
  Trainer a(c, FreshModel(c), &data, nullptr, RunDir() + "_a", "test");
  a.Run();
  Trainer b(c, FreshModel(c), &data, nullptr, RunDir() + "_b", "test");
  b.Run();
  const auto wa = Snapshot(*a.model()), wb = Snapshot(*b.model());
  for (const auto& [name, t] : wa) EXPECT_TRUE(torch::equal(t, wb.at(name))) << name;
}

TEST_F(TrainerTest, AugmentImagesChangesTheDrawNotTheCache) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  TrainingData data({*scan_}, c, torch::kCPU);
  const TrainingExample cached = data.Get(0);
  const torch::Tensor original = cached.input.images.clone();
  TrainingExample off = data.Get(0);
  std::mt19937_64 rng(7);
  AugmentImages(&off, c, rng);
  EXPECT_TRUE(off.input.images.is_same(cached.input.images));  // all 0: untouched
  c.augment_exposure = 0.3;
  c.augment_view_exposure = 0.05;
  c.augment_white_balance = 0.1;
  c.augment_blur = 1.5;
  c.augment_noise = 0.02;
  auto augmented = [&](uint64_t seed) {
    TrainingExample ex = data.Get(0);
    std::mt19937_64 r(seed);
    AugmentImages(&ex, c, r);
    return ex.input.images;
  };
  const torch::Tensor a = augmented(1), a2 = augmented(1), b = augmented(2);
  EXPECT_TRUE(torch::equal(a, a2));  // the draw's seed decides everything
  EXPECT_FALSE(torch::equal(a, b));
  EXPECT_EQ(a.sizes(), original.sizes());
  EXPECT_GE(a.min().item<float>(), 0.f);
  EXPECT_LE(a.max().item<float>(), 1.f);
  EXPECT_GT((a - original).abs().mean().item<float>(), 1e-3f);
  EXPECT_TRUE(torch::equal(data.Get(0).input.images, original));  // the cache kept its copy
  // Exposure alone: every view scaled by one gain per channel, up to clipping.
  TrainConfig gain_only = SmallConfig(TrainMode::kSupervised);
  gain_only.augment_exposure = 0.3;
  TrainingExample ex = data.Get(0);
  std::mt19937_64 r(3);
  AugmentImages(&ex, gain_only, r);
  const torch::Tensor unclipped = (original > 0.05) & (ex.input.images < 0.99);
  const torch::Tensor ratio =
      ex.input.images.masked_select(unclipped) / original.masked_select(unclipped);
  EXPECT_NEAR(ratio.min().item<float>(), ratio.max().item<float>(), 1e-4);
  TrainConfig bad = SmallConfig(TrainMode::kSupervised);
  bad.augment_noise = -0.1;
  EXPECT_THROW(bad.Validate(), InputError);
}

// Each validation dataset scored on its own beside the pooled figures, logged per step.
TEST_F(TrainerTest, ValidationPerSourceIsLoggedBesideThePool) {
  TrainConfig c = SmallConfig(TrainMode::kSupervised);
  c.iterations = 2;
  c.val_every = 1;
  c.val_samples_per_source = 3;
  TrainingData train({*scan_}, c, torch::kCPU);
  TrainingData val({*scan_, *scan_ + ",scenes=" + fs::path(*scan_).filename().string()}, c,
                   torch::kCPU);
  Trainer trainer(c, FreshModel(c), &train, &val, RunDir(), "test");
  const ValidationResult v = trainer.Validate();
  ASSERT_EQ(v.sources.size(), 2u);
  EXPECT_EQ(v.samples, 6);
  for (const auto& src : v.sources) {
    EXPECT_EQ(src.samples, 3);
    EXPECT_TRUE(std::isfinite(src.abs_rel));
    EXPECT_NEAR(src.abs_rel, v.abs_rel, 1e-9);  // the same scan twice: the same figures
  }
  EXPECT_NE(FormatValidation(v).find(v.sources[0].name + ": AbsRel"), std::string::npos);
  trainer.Run();
  std::ifstream log(fs::path(RunDir()) / "val_sources.csv");
  std::string header, line;
  ASSERT_TRUE(std::getline(log, header));
  EXPECT_EQ(header, "step,source,samples,abs_rel,mae,delta_1.25");
  int rows = 0;
  while (std::getline(log, line)) ++rows;
  EXPECT_EQ(rows, 2 * 3);  // steps 0, 1 and 2, two sources each
}

TEST(SupervisedL1Test, RelativeWeighsNearAndFarAlike) {
  // Two pixels 10 % off, at 1 m and at 20 m, and a masked one.
  const torch::Tensor gt = torch::tensor({1.0f, 20.0f, 5.0f}).view({1, 1, 3});
  const torch::Tensor d = torch::tensor({1.1f, 18.0f, 0.0f}).view({1, 1, 3});
  const torch::Tensor mask = torch::tensor({true, true, false}).view({1, 1, 3});
  EXPECT_NEAR(SupervisedL1(d, gt, mask).item<double>(), (0.1 + 2.0) / 2, 1e-5);
  EXPECT_NEAR(SupervisedL1(d, gt, mask, true).item<double>(), 0.1, 1e-5);
  TrainConfig c;
  EXPECT_FALSE(c.relative_sup_loss());
  c.sup_loss = "relative_l1";
  EXPECT_TRUE(c.relative_sup_loss());
  c.sup_loss = "l2";
  EXPECT_THROW(c.Validate(), InputError);
}

TEST(TrainConfigTest, EveryValidateErrorNamesAFieldOfTheTable) {
  EXPECT_GT(test::ExpectValidateNamesTableFields(TrainConfigFields(), TrainConfig()), 30);
}

TEST(TrainConfigTest, YamlRoundTripAndErrors) {
  TrainConfig c;
  c.mode = TrainMode::kMeta;
  c.meta_alpha = 3e-5;
  c.abs_thresholds = {0.01, 0.2};
  c.use_confidence_mask = false;
  const fs::path dir = test::MakeScratchDir("amvs_cfg");
  const std::string path = (dir / "c.yaml").string();
  std::ofstream(path) << TrainConfigToYaml(c);
  TrainConfig back;
  LoadTrainConfigYaml(path, &back);
  EXPECT_EQ(TrainConfigToYaml(back), TrainConfigToYaml(c));

  std::ofstream(path) << "mode: meta\nmeta_alfa: 0.1\n";
  try {
    LoadTrainConfigYaml(path, &back);
    FAIL() << "unknown key accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("meta_alfa"), std::string::npos);
  }
  std::ofstream(path) << "lr: fast\n";
  EXPECT_THROW(LoadTrainConfigYaml(path, &back), InputError);
  std::ofstream(path) << "mode: [unclosed\n";
  EXPECT_THROW(LoadTrainConfigYaml(path, &back), InputError);
  TrainConfig bad;
  bad.num_depths = 30;
  EXPECT_THROW(bad.Validate(), InputError);
  bad = TrainConfig();
  bad.width = 100;
  EXPECT_THROW(bad.Validate(), InputError);
  bad = TrainConfig();
  bad.num_depths = 100000;
  EXPECT_THROW(bad.Validate(), InputError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace adaptive_mvs
