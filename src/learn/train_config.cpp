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
  RequireField(iterations >= 0, name(iterations), "must be >= 0");
  RequireField(batch_size >= 1 && batch_size <= 64, name(batch_size), "must be 1..64");
  RequireField(accumulate >= 1 && accumulate <= 1024, name(accumulate), "must be 1..1024");
  RequireField(optimizer == "adam" || optimizer == "sgd", name(optimizer),
               "unknown optimiser '" + optimizer + "'; use adam or sgd");
  RequireField(lr_schedule == "constant" || lr_schedule == "step" || lr_schedule == "cosine",
               name(lr_schedule),
               "unknown schedule '" + lr_schedule + "'; use constant, step or cosine");
  RequireField(std::isfinite(lr) && lr >= 0 && lr <= 10, name(lr),
               "must be in [0, 10] (0 = the mode's default rate)");
  RequireField(lr_decay > 0 && lr_decay <= 1, name(lr_decay), "must be in (0, 1]");
  RequireField(lr_decay_every >= 1, name(lr_decay_every), "must be >= 1");
  RequireField(std::isfinite(weight_decay) && weight_decay >= 0, name(weight_decay),
               "must be >= 0");
  RequireField(meta_k >= 1 && meta_k <= 100, name(meta_k), "must be 1..100 inner steps");
  RequireField(meta_batch >= 1 && meta_batch <= 256, name(meta_batch), "must be 1..256 tasks");
  RequireField(meta_alpha >= 0, name(meta_alpha), "must be >= 0");
  RequireField(meta_rate_lr > 0 && meta_rate_lr <= 1, name(meta_rate_lr), "must be in (0, 1]");
  RequireField(meta_rate_range >= 1 && meta_rate_range <= 1e6, name(meta_rate_range),
               "must be in 1..1e6 (a factor either side of meta_alpha)");
  RequireField(!meta_learn_rates || mode == TrainMode::kMeta, name(meta_learn_rates),
               "learns the inner rates of meta-learning: only with mode meta");
  RequireField(!meta_learn_rates || (meta_alpha > 0 && meta_alpha * meta_rate_range < 1),
               name(meta_learn_rates),
               "needs meta_alpha > 0 and meta_alpha * meta_rate_range < 1 (the rates start at "
               "alpha and stay within alpha / range .. alpha * range)");
  RequireField(meta_outer_every >= 2, name(meta_outer_every),
               "must be >= 2 (every n-th reference is an outer example, the rest inner examples)");
  for (const double* g :
       {&loss.gamma_photo, &loss.gamma_ssim, &loss.gamma_smooth, &loss.gamma_mask}) {
    RequireField(*g >= 0, name(*g), "loss weights must be >= 0");
  }
  RequireField(num_sources >= 1 && num_sources <= 16, name(num_sources), "must be 1..16");
  RequireField(
      num_depths >= 8 && num_depths % 8 == 0 && num_depths <= 1024, name(num_depths),
      "must be a multiple of 8 (the cost-regularisation U-Net halves D three times) up to "
      "1024 (about 5 MB of cost volume per plane at 320x256, several times that to train), "
      "got " +
          std::to_string(num_depths));
  depth_sampling_enum();
  RequireField(depth_min >= 0 && depth_max >= 0, name(depth_min) + "/" + name(depth_max),
               "must be >= 0");
  RequireField((depth_min == 0 && depth_max == 0) || (depth_min > 0 && depth_max > depth_min),
               name(depth_min) + "/" + name(depth_max),
               "give both with 0 < depth_min < depth_max, or neither (the data's own ranges)");
  RequireField(sup_loss == "l1" || sup_loss == "relative_l1", name(sup_loss),
               "must be l1 or relative_l1, not '" + sup_loss + "'");
  RequireField(!per_sample_range || depth_min > 0, name(per_sample_range),
               "needs depth_min/depth_max: the outer range the checkpoint records");
  RequireField(std::isfinite(range_jitter) && range_jitter >= 1 && range_jitter <= 100,
               name(range_jitter), "must be 1..100 (a factor; 1 = off)");
  RequireField((width == 0) == (height == 0), name(width) + "/" + name(height),
               "give both or neither");
  RequireField(
      width % 32 == 0 && height % 32 == 0 && width >= 0 && height >= 0,
      name(width) + "/" + name(height),
      "must be multiples of 32 (the depth grid is 1/4 size and its sides must divide by 8), "
      "got " +
          std::to_string(width) + "x" + std::to_string(height));
  RequireField((crop_width == 0) == (crop_height == 0), name(crop_width) + "/" + name(crop_height),
               "give both or neither");
  RequireField(crop_width % 32 == 0 && crop_height % 32 == 0 && crop_width >= 0 && crop_height >= 0,
               name(crop_width) + "/" + name(crop_height), "must be multiples of 32");
  RequireField(
      crop_width == 0 || width == 0 || (crop_width <= width && crop_height <= height),
      name(crop_width) + "/" + name(crop_height),
      "must fit in width x height (" + std::to_string(width) + "x" + std::to_string(height) + ")");
  RequireField(val_every >= 0, name(val_every), "must be >= 0 (0: no validation)");
  RequireField(checkpoint_every >= 0, name(checkpoint_every), "must be >= 0 (0: at the end only)");
  RequireField(log_every >= 1, name(log_every), "must be >= 1");
  RequireField(dist_check_every >= 0, name(dist_check_every),
               "must be >= 0 (0: only at checkpoints)");
  RequireField(val_samples >= 0, name(val_samples), "must be >= 0");
  RequireField(val_samples_per_source >= 0, name(val_samples_per_source),
               "must be >= 0 (0: val_samples over all validation data)");
  auto augment_in = [&](const double& value, double limit, const char* limit_text) {
    RequireField(std::isfinite(value) && value >= 0 && value <= limit, name(value),
                 std::string("must be 0..") + limit_text + " (0: off)");
  };
  augment_in(augment_exposure, 2, "2");
  augment_in(augment_view_exposure, 2, "2");
  augment_in(augment_white_balance, 1, "1");
  augment_in(augment_blur, 10, "10 pixels");
  augment_in(augment_noise, 0.5, "0.5");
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
