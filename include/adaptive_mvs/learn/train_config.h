// Everything a training run needs to be reproduced: the mode, the optimisation, the losses, the
// data preparation and the bookkeeping. Defaults are the paper's values (docs/TRAINING.md)
// where it states one. One table of fields drives the YAML file, the command-line flags and the
// config.yaml a run writes, so every value can be set in either place.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/loss/self_supervised_loss_config.h"

namespace adaptive_mvs {

enum class TrainMode { kSupervised, kSelfSupervised, kMeta, kFinetune };

// "sup", "self", "meta", "finetune".
std::string TrainModeName(TrainMode mode);
// Throws InputError(source, ...) listing the valid names.
TrainMode ParseTrainMode(const std::string& name, const std::string& source);

struct TrainConfig {
  TrainMode mode = TrainMode::kSupervised;
  int64_t iterations = 1000;  // optimiser steps (meta: meta-iterations)
  int batch_size = 1;         // samples stacked per forward pass (sup, self, finetune)
  int accumulate = 1;         // forward passes whose gradients are summed per step
  // Learning rate of the (outer) optimiser; <= 0 = the mode's default: sup/self 1e-3,
  // meta beta = 1e-4, finetune 1e-7 (the paper's values for meta and fine-tuning).
  double lr = 0;
  std::string optimizer = "adam";  // adam | sgd (outer optimiser)
  double weight_decay = 0;
  std::string lr_schedule = "step";  // constant | step | cosine
  double lr_decay = 0.9;             // step: multiply by this ...
  int64_t lr_decay_every = 10000;    // ... every this many steps
  double grad_clip = 1.0;            // max global gradient norm; <= 0 = no clipping

  // Meta-learning (Algorithm 1): k inner SGD steps on L_self with rate alpha, one per example.
  int meta_k = 3;
  double meta_alpha = 1e-4;
  // Every n-th reference of a scene is kept for the outer (validation) example of its tasks;
  // the others feed the inner loop.
  int meta_outer_every = 4;
  // Tasks per meta-iteration (per process): their outer gradients are averaged. With N
  // processes (docs/TRAINING.md) each takes its own meta_batch tasks: the meta-batch is
  // N * meta_batch.
  int meta_batch = 1;
  // Learned inner rates (Meta-SGD, one rate per parameter tensor, first-order): each tensor's
  // inner step size starts at alpha and is trained with the outer step, by Adam at
  // meta_rate_lr on its logarithm, kept within alpha / meta_rate_range .. alpha *
  // meta_rate_range. The rates are saved in the checkpoint (CheckpointInfo::inner_rates), where
  // the online adapter's "meta_sgd" optimiser reads them.
  bool meta_learn_rates = false;
  double meta_rate_lr = 1e-2;
  double meta_rate_range = 100;

  // Fine-tuning.
  bool freeze_confidence = false;  // keep tau fixed in sup/self/meta too (finetune always does)
  bool freeze_bn = false;          // BatchNorm uses and keeps its running statistics
  // Train tau alone (mode self): every other weight and its BatchNorm statistics stay as they
  // are. The control that separates what the meta stage gives C_tau from what it gives the depth
  // network (docs/ABLATION.md).
  bool confidence_only = false;

  // Self-supervised loss.
  bool use_confidence_mask = true;  // false: C_tau is neither used nor trained
  // Its weights (fields gamma_photo, gamma_ssim, gamma_smooth, gamma_mask), defined once with the
  // loss; view_reduction and normalize_exposure keep the loss's defaults in training.
  SelfSupervisedLossConfig loss;

  // Supervised loss: l1 (MVSNet's, in depth units: far scenes weigh the most) | relative_l1
  // (|D - D_gt| / D_gt, scale-free like AbsRel: for data whose depth spans 0.3 m to tens of
  // metres). Used by sup, by meta's outer step and by the L_sup of validation.
  std::string sup_loss = "l1";
  bool relative_sup_loss() const { return sup_loss == "relative_l1"; }

  // Model: the half-resolution depth refinement (model/refine_net.h), trained with the rest.
  // With --init weights that lack it, a fresh one is added (zero-initialised: it starts as the
  // upsampled coarse depth); weights that have it keep it whatever this says.
  bool refine = false;

  // Data preparation.
  int num_sources = 2;                           // N (paper: 2 for training)
  int num_depths = 64;                           // D
  std::string depth_sampling = "inverse_depth";  // uniform_depth | inverse_depth
  double depth_min = 0;  // both > 0: this range for every sample; else the data's own
  double depth_max = 0;
  // With depth_min/depth_max set: each sample keeps its own range (the data's, clipped to
  // depth_min..depth_max), and the checkpoint records depth_min..depth_max as the outer range
  // that scene-fitted inference starts from (pipeline/depth_range.h). All D planes span the
  // sample's range, as they span a fitted range at inference (depth_range_planes: all).
  bool per_sample_range = false;
  // Training examples: each end of a sample's range is widened by its own random factor,
  // log-uniform in 1..range_jitter (depth_min / f1, depth_max * f2, inside the outer range when
  // there is one), so that the network meets ranges as loose as a scene fit's, not only the
  // ground truth's. Validation widens both ends by sqrt(range_jitter). 1 = off.
  double range_jitter = 1.0;
  int width = 320;  // every sample resized to this (multiples of 32); 0 = the data's size
  int height = 256;
  // Training examples: a random crop of this size (multiples of 32, at most width x height;
  // 0 = the whole image), the same window in every view, offsets on the 8-pixel lattice so the
  // depth grids stay aligned. The pixels keep the scale of the whole image (the intrinsics
  // move with the window), at a fraction of the cost of a pass. Validation uses whole images.
  int crop_width = 0;
  int crop_height = 0;
  bool cache_samples = true;  // keep prepared tensors in memory (small datasets)
  // Photometric augmentation of training examples, what real cameras do to their images
  // (validation sees the images as they are; all 0 = off). Each draw takes its own values:
  // - exposure: one gain for all views, log-uniform in e^-a..e^a;
  // - view_exposure: a further gain per view in e^-a..e^a (auto exposure between frames);
  // - white_balance: a gain per colour channel in e^-a..e^a, the same in every view;
  // - blur: with probability 1/2, a Gaussian of sigma uniform in 0..this (pixels of the
  //   training size) on each view (defocus, motion);
  // - noise: Gaussian noise of a standard deviation uniform in 0..this (image values 0..1).
  double augment_exposure = 0;
  double augment_view_exposure = 0;
  double augment_white_balance = 0;
  double augment_blur = 0;
  double augment_noise = 0;
  bool augments() const {
    return augment_exposure > 0 || augment_view_exposure > 0 || augment_white_balance > 0 ||
           augment_blur > 0 || augment_noise > 0;
  }

  // Bookkeeping.
  int64_t val_every = 200;  // steps between validations (0 = only at the start and the end)
  int val_samples = 32;     // validation samples used (0 = all)
  // > 0: up to this many validation samples of every validation dataset (evenly spaced in
  // each) in place of val_samples over all, each dataset also scored on its own
  // (val_sources.csv): a few real held-out segments beside a large rendered set.
  int val_samples_per_source = 0;
  std::vector<double> abs_thresholds = {0.05, 0.1};  // "within X" metrics (data units)
  int64_t checkpoint_every = 200;
  int64_t log_every = 10;
  // Several processes: steps between the check that every process holds the same weights
  // (a per-tensor checksum compared across them; the run stops with an error if they drifted).
  int64_t dist_check_every = 50;
  uint64_t seed = 1;
  int threads = 0;  // intra-op threads; 0 = hardware concurrency
  std::string device = "cpu";

  // Depth sampling as the enum; throws InputError for an unknown name.
  DepthSampling depth_sampling_enum() const;
  // The learning rate after applying the mode's default.
  double effective_lr() const;
  // Throws InputError naming the field and the valid range.
  void Validate() const;
};

// One entry per TrainConfig field: its name (as in YAML and --name on the command line), a
// help line, and accessors converting from / to text.
using TrainConfigField = ConfigField<TrainConfig>;
const std::vector<TrainConfigField>& TrainConfigFields();

// Applies a YAML mapping (file) of field names to values on top of `config`. Unknown keys and
// malformed values are InputErrors naming the file and the key.
void LoadTrainConfigYaml(const std::string& path, TrainConfig* config);
// The whole config as YAML text (what a run saves as config.yaml).
std::string TrainConfigToYaml(const TrainConfig& config);

}  // namespace adaptive_mvs
