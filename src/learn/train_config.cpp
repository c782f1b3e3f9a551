#include "adaptive_mvs/learn/train_config.h"

#include <cmath>
#include <iomanip>
#include <limits>
#include <set>
#include <sstream>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

template <typename T>
TrainConfigField Field(const std::string& name, const std::string& help, T TrainConfig::*member) {
  return MakeConfigField(name, help, member);
}

// The steps, their batches, the optimiser, its rate and its schedule.
void ValidateOptimisation(const TrainConfig& c, const ConfigFieldNamer& name) {
  RequireField(c.iterations >= 0, name(c.iterations), "must be >= 0");
  RequireField(c.batch_size >= 1 && c.batch_size <= 64, name(c.batch_size), "must be 1..64");
  RequireField(c.accumulate >= 1 && c.accumulate <= 1024, name(c.accumulate), "must be 1..1024");
  RequireField(c.optimizer == "adam" || c.optimizer == "sgd", name(c.optimizer),
               "unknown optimiser '" + c.optimizer + "'; use adam or sgd");
  RequireField(c.lr_schedule == "constant" || c.lr_schedule == "step" || c.lr_schedule == "cosine",
               name(c.lr_schedule),
               "unknown schedule '" + c.lr_schedule + "'; use constant, step or cosine");
  RequireField(std::isfinite(c.lr) && c.lr >= 0 && c.lr <= 10, name(c.lr),
               "must be in [0, 10] (0 = the mode's default rate)");
  RequireField(c.lr_decay > 0 && c.lr_decay <= 1, name(c.lr_decay), "must be in (0, 1]");
  RequireField(c.lr_decay_every >= 1, name(c.lr_decay_every), "must be >= 1");
  RequireField(std::isfinite(c.weight_decay) && c.weight_decay >= 0, name(c.weight_decay),
               "must be >= 0");
}

// Meta-learning: the inner loop, the tasks and the learned inner rates.
void ValidateMeta(const TrainConfig& c, const ConfigFieldNamer& name) {
  RequireField(c.meta_k >= 1 && c.meta_k <= 100, name(c.meta_k), "must be 1..100 inner steps");
  RequireField(c.meta_batch >= 1 && c.meta_batch <= 256, name(c.meta_batch),
               "must be 1..256 tasks");
  RequireField(c.meta_alpha >= 0, name(c.meta_alpha), "must be >= 0");
  RequireField(c.meta_rate_lr > 0 && c.meta_rate_lr <= 1, name(c.meta_rate_lr),
               "must be in (0, 1]");
  RequireField(c.meta_rate_range >= 1 && c.meta_rate_range <= 1e6, name(c.meta_rate_range),
               "must be in 1..1e6 (a factor either side of meta_alpha)");
  RequireField(!c.meta_learn_rates || c.mode == TrainMode::kMeta, name(c.meta_learn_rates),
               "learns the inner rates of meta-learning: only with mode meta");
  RequireField(!c.meta_learn_rates || (c.meta_alpha > 0 && c.meta_alpha * c.meta_rate_range < 1),
               name(c.meta_learn_rates),
               "needs meta_alpha > 0 and meta_alpha * meta_rate_range < 1 (the rates start at "
               "alpha and stay within alpha / range .. alpha * range)");
  RequireField(c.meta_outer_every >= 2, name(c.meta_outer_every),
               "must be >= 2 (every n-th reference is an outer example, the rest inner examples)");
}

// The loss weights, the model's size and its depth range.
void ValidateModelAndDepth(const TrainConfig& c, const ConfigFieldNamer& name) {
  for (const double* g :
       {&c.loss.gamma_photo, &c.loss.gamma_ssim, &c.loss.gamma_smooth, &c.loss.gamma_mask}) {
    RequireField(*g >= 0, name(*g), "loss weights must be >= 0");
  }
  RequireField(c.num_sources >= 1 && c.num_sources <= 16, name(c.num_sources), "must be 1..16");
  RequireField(
      c.num_depths >= 8 && c.num_depths % 8 == 0 && c.num_depths <= 1024, name(c.num_depths),
      "must be a multiple of 8 (the cost-regularisation U-Net halves D three times) up to "
      "1024 (about 5 MB of cost volume per plane at 320x256, several times that to train), "
      "got " +
          std::to_string(c.num_depths));
  c.depth_sampling_enum();
  RequireField(c.depth_min >= 0 && c.depth_max >= 0, name(c.depth_min) + "/" + name(c.depth_max),
               "must be >= 0");
  RequireField(
      (c.depth_min == 0 && c.depth_max == 0) || (c.depth_min > 0 && c.depth_max > c.depth_min),
      name(c.depth_min) + "/" + name(c.depth_max),
      "give both with 0 < depth_min < depth_max, or neither (the data's own ranges)");
  RequireField(c.sup_loss == "l1" || c.sup_loss == "relative_l1", name(c.sup_loss),
               "must be l1 or relative_l1, not '" + c.sup_loss + "'");
  RequireField(!c.per_sample_range || c.depth_min > 0, name(c.per_sample_range),
               "needs depth_min/depth_max: the outer range the checkpoint records");
  RequireField(std::isfinite(c.range_jitter) && c.range_jitter >= 1 && c.range_jitter <= 100,
               name(c.range_jitter), "must be 1..100 (a factor; 1 = off)");
}

// The input size and the training crop.
void ValidateImageSizes(const TrainConfig& c, const ConfigFieldNamer& name) {
  RequireField((c.width == 0) == (c.height == 0), name(c.width) + "/" + name(c.height),
               "give both or neither");
  RequireField(
      c.width % 32 == 0 && c.height % 32 == 0 && c.width >= 0 && c.height >= 0,
      name(c.width) + "/" + name(c.height),
      "must be multiples of 32 (the depth grid is 1/4 size and its sides must divide by 8), "
      "got " +
          std::to_string(c.width) + "x" + std::to_string(c.height));
  RequireField((c.crop_width == 0) == (c.crop_height == 0),
               name(c.crop_width) + "/" + name(c.crop_height), "give both or neither");
  RequireField(
      c.crop_width % 32 == 0 && c.crop_height % 32 == 0 && c.crop_width >= 0 && c.crop_height >= 0,
      name(c.crop_width) + "/" + name(c.crop_height), "must be multiples of 32");
  RequireField(
      c.crop_width == 0 || c.width == 0 || (c.crop_width <= c.width && c.crop_height <= c.height),
      name(c.crop_width) + "/" + name(c.crop_height),
      "must fit in width x height (" + std::to_string(c.width) + "x" + std::to_string(c.height) +
          ")");
}

// How often the run validates, checkpoints, logs and compares its processes, and on what.
void ValidateCadence(const TrainConfig& c, const ConfigFieldNamer& name) {
  RequireField(c.val_every >= 0, name(c.val_every), "must be >= 0 (0: no validation)");
  RequireField(c.checkpoint_every >= 0, name(c.checkpoint_every),
               "must be >= 0 (0: at the end only)");
  RequireField(c.log_every >= 1, name(c.log_every), "must be >= 1");
  RequireField(c.dist_check_every >= 0, name(c.dist_check_every),
               "must be >= 0 (0: only at checkpoints)");
  RequireField(c.val_samples >= 0, name(c.val_samples), "must be >= 0");
  RequireField(c.val_samples_per_source >= 0, name(c.val_samples_per_source),
               "must be >= 0 (0: val_samples over all validation data)");
}

void ValidateAugmentation(const TrainConfig& c, const ConfigFieldNamer& name) {
  auto augment_in = [&](const double& value, double limit, const char* limit_text) {
    RequireField(std::isfinite(value) && value >= 0 && value <= limit, name(value),
                 std::string("must be 0..") + limit_text + " (0: off)");
  };
  augment_in(c.augment_exposure, 2, "2");
  augment_in(c.augment_view_exposure, 2, "2");
  augment_in(c.augment_white_balance, 1, "1");
  augment_in(c.augment_blur, 10, "10 pixels");
  augment_in(c.augment_noise, 0.5, "0.5");
}

}  // namespace

std::string TrainModeName(TrainMode mode) {
  switch (mode) {
    case TrainMode::kSupervised:
      return "sup";
    case TrainMode::kSelfSupervised:
      return "self";
    case TrainMode::kMeta:
      return "meta";
    case TrainMode::kFinetune:
      return "finetune";
  }
  return "?";
}

TrainMode ParseTrainMode(const std::string& name, const std::string& source) {
  for (TrainMode m : {TrainMode::kSupervised, TrainMode::kSelfSupervised, TrainMode::kMeta,
                      TrainMode::kFinetune}) {
    if (TrainModeName(m) == TrimSpaces(name)) return m;
  }
  throw InputError(source, "unknown training mode '" + name +
                               "'; use sup (supervised), self (self-supervised), meta "
                               "(first-order MAML) or finetune (self-supervised, tau frozen)");
}

DepthSampling TrainConfig::depth_sampling_enum() const {
  try {
    return ParseDepthSampling(depth_sampling);
  } catch (const std::exception&) {
    throw InputError("depth_sampling", "unknown sampling '" + depth_sampling +
                                           "'; use uniform_depth or inverse_depth");
  }
}

double TrainConfig::effective_lr() const {
  if (lr > 0) return lr;
  switch (mode) {
    case TrainMode::kMeta:
      return 1e-4;
    case TrainMode::kFinetune:
      return 1e-7;
    default:
      return 1e-3;
  }
}

void TrainConfig::Validate() const {
  const ConfigFieldNamer name(TrainConfigFields(), *this);
  ValidateOptimisation(*this, name);
  ValidateMeta(*this, name);
  ValidateModelAndDepth(*this, name);
  ValidateImageSizes(*this, name);
  ValidateCadence(*this, name);
  ValidateAugmentation(*this, name);
  for (double t : abs_thresholds)
    RequireField(t > 0, name(abs_thresholds), "thresholds must be > 0");
  RequireField(threads >= 0 && threads <= 1024, name(threads), "must be 0..1024");
  RequireField(!device.empty(), name(device), "must be cpu, cuda or cuda:N");
  RequireField(!confidence_only || (mode == TrainMode::kSelfSupervised && use_confidence_mask &&
                                    !freeze_confidence),
               name(confidence_only),
               "trains tau on L_self: it needs mode self, use_confidence_mask true and "
               "freeze_confidence false");
}

const std::vector<TrainConfigField>& TrainConfigFields() {
  static const std::vector<TrainConfigField> fields = [] {
    using C = TrainConfig;
    std::vector<TrainConfigField> f;
    TrainConfigField mode;
    mode.name = "mode";
    mode.help = "sup | self | meta | finetune";
    mode.set = [](C& c, const std::string& v) { c.mode = ParseTrainMode(v, "mode"); };
    mode.get = [](const C& c) { return TrainModeName(c.mode); };
    mode.address = [](const C& c) -> const void* { return &c.mode; };
    f.push_back(mode);
    f.push_back(Field("iterations", "optimiser steps (meta: meta-iterations)", &C::iterations));
    f.push_back(Field("batch_size", "samples per forward pass", &C::batch_size));
    f.push_back(
        Field("accumulate", "forward passes whose gradients are summed per step", &C::accumulate));
    f.push_back(Field("lr",
                      "(outer) learning rate; 0 = mode default (sup/self 1e-3, meta 1e-4, "
                      "finetune 1e-7)",
                      &C::lr));
    f.push_back(Field("optimizer", "adam | sgd", &C::optimizer));
    f.push_back(Field("weight_decay", "L2 weight decay", &C::weight_decay));
    f.push_back(Field("lr_schedule", "constant | step | cosine", &C::lr_schedule));
    f.push_back(Field("lr_decay", "step schedule: factor", &C::lr_decay));
    f.push_back(Field("lr_decay_every", "step schedule: steps between decays", &C::lr_decay_every));
    f.push_back(Field("grad_clip", "max gradient norm (<= 0: off)", &C::grad_clip));
    f.push_back(Field("meta_k", "meta: inner SGD steps per task", &C::meta_k));
    f.push_back(Field("meta_alpha", "meta: inner learning rate alpha", &C::meta_alpha));
    f.push_back(Field("meta_outer_every",
                      "meta: every n-th reference of a scene is an outer "
                      "(validation) example",
                      &C::meta_outer_every));
    f.push_back(Field("meta_batch",
                      "meta: tasks per meta-iteration and process (outer "
                      "gradients averaged)",
                      &C::meta_batch));
    f.push_back(Field("meta_learn_rates",
                      "meta: learn one inner rate per parameter tensor (Meta-SGD, first-order), "
                      "saved in the checkpoint for the adapter's meta_sgd optimiser",
                      &C::meta_learn_rates));
    f.push_back(Field("meta_rate_lr", "meta_learn_rates: Adam rate on the log inner rates",
                      &C::meta_rate_lr));
    f.push_back(Field("meta_rate_range",
                      "meta_learn_rates: rates stay within alpha / range .. alpha * range",
                      &C::meta_rate_range));
    f.push_back(Field("freeze_confidence", "keep tau (the confidence net) fixed (finetune: always)",
                      &C::freeze_confidence));
    f.push_back(
        Field("freeze_bn", "BatchNorm uses and keeps its running statistics", &C::freeze_bn));
    f.push_back(Field("confidence_only",
                      "self: train tau alone, every other weight (and BatchNorm) fixed",
                      &C::confidence_only));
    f.push_back(Field("use_confidence_mask", "weight L_self by C_tau (false: no mask)",
                      &C::use_confidence_mask));
    using L = SelfSupervisedLossConfig;
    f.push_back(MakeNestedConfigField("gamma_photo", "L_self: photometric L1 weight", &C::loss,
                                      &L::gamma_photo));
    f.push_back(
        MakeNestedConfigField("gamma_ssim", "L_self: SSIM weight", &C::loss, &L::gamma_ssim));
    f.push_back(MakeNestedConfigField("gamma_smooth", "L_self: smoothness weight", &C::loss,
                                      &L::gamma_smooth));
    f.push_back(MakeNestedConfigField("gamma_mask", "L_self: -log(C_tau) regulariser weight",
                                      &C::loss, &L::gamma_mask));
    f.push_back(Field("sup_loss",
                      "supervised loss: l1 (depth units) | relative_l1 "
                      "(|D - D_gt| / D_gt)",
                      &C::sup_loss));
    f.push_back(Field("refine",
                      "half-resolution depth refinement (added to --init weights "
                      "without one; kept in weights that have one)",
                      &C::refine));
    f.push_back(Field("num_sources", "source views per sample (N)", &C::num_sources));
    f.push_back(Field("num_depths", "depth hypotheses (D, multiple of 8)", &C::num_depths));
    f.push_back(Field("depth_sampling", "uniform_depth | inverse_depth", &C::depth_sampling));
    f.push_back(Field("depth_min", "fixed depth range start (0: the data's)", &C::depth_min));
    f.push_back(Field("depth_max", "fixed depth range end (0: the data's)", &C::depth_max));
    f.push_back(Field("per_sample_range",
                      "each sample's own range inside depth_min..depth_max "
                      "(recorded as the outer range)",
                      &C::per_sample_range));
    f.push_back(Field("range_jitter",
                      "widen each end of a training sample's range by a random "
                      "factor in 1..this (1: off)",
                      &C::range_jitter));
    f.push_back(Field("width", "training image width (multiple of 32; 0: data's)", &C::width));
    f.push_back(Field("height", "training image height (multiple of 32; 0: data's)", &C::height));
    f.push_back(Field("crop_width",
                      "training examples: random crop width (multiple of 32; 0: "
                      "whole image)",
                      &C::crop_width));
    f.push_back(Field("crop_height", "training examples: random crop height", &C::crop_height));
    f.push_back(Field("cache_samples", "keep prepared samples in memory", &C::cache_samples));
    f.push_back(Field("augment_exposure",
                      "training draws: one gain for all views in e^-a..e^a (0: off)",
                      &C::augment_exposure));
    f.push_back(Field("augment_view_exposure",
                      "training draws: a further gain per view in e^-a..e^a (0: off)",
                      &C::augment_view_exposure));
    f.push_back(Field("augment_white_balance",
                      "training draws: a gain per colour channel in e^-a..e^a (0: off)",
                      &C::augment_white_balance));
    f.push_back(Field("augment_blur",
                      "training draws: Gaussian blur of sigma up to this, pixels, half of "
                      "the draws (0: off)",
                      &C::augment_blur));
    f.push_back(Field("augment_noise",
                      "training draws: Gaussian noise of std up to this (images 0..1; 0: off)",
                      &C::augment_noise));
    f.push_back(Field("val_every", "steps between validations", &C::val_every));
    f.push_back(Field("val_samples", "validation samples (0: all)", &C::val_samples));
    f.push_back(Field("val_samples_per_source",
                      "validation samples of each validation dataset, each also scored on "
                      "its own in val_sources.csv (0: val_samples over all)",
                      &C::val_samples_per_source));
    f.push_back(Field("abs_thresholds", "'within X' depth thresholds, e.g. [0.05, 0.1]",
                      &C::abs_thresholds));
    f.push_back(Field("checkpoint_every", "steps between checkpoints", &C::checkpoint_every));
    f.push_back(Field("log_every", "steps between log lines", &C::log_every));
    f.push_back(Field("dist_check_every",
                      "several processes: steps between weight-equality "
                      "checks (0: at checkpoints only)",
                      &C::dist_check_every));
    f.push_back(Field("seed", "random seed (weights, sampling)", &C::seed));
    f.push_back(Field("threads", "intra-op threads (0: one per core)", &C::threads));
    f.push_back(Field("device", "cpu | cuda | cuda:N", &C::device));
    return f;
  }();
  return fields;
}

void LoadTrainConfigYaml(const std::string& path, TrainConfig* config) {
  ApplyConfigValues(ReadYamlKeyValues(path), TrainConfigFields(), path, config);
}

std::string TrainConfigToYaml(const TrainConfig& config) {
  return ConfigToYamlText(TrainConfigFields(), config);
}

}  // namespace adaptive_mvs
