# amvs train: effective configuration (load it with --config)
mode: sup  # sup | self | meta | finetune
iterations: 1000  # optimiser steps (meta: meta-iterations)
batch_size: 1  # samples per forward pass
accumulate: 1  # forward passes whose gradients are summed per step
lr: 0.0002  # (outer) learning rate; 0 = mode default (sup/self 1e-3, meta 1e-4, finetune 1e-7)
optimizer: adam  # adam | sgd
weight_decay: 0  # L2 weight decay
lr_schedule: cosine  # constant | step | cosine
lr_decay: 0.9  # step schedule: factor
lr_decay_every: 10000  # step schedule: steps between decays
grad_clip: 1  # max gradient norm (<= 0: off)
meta_k: 3  # meta: inner SGD steps per task
meta_alpha: 0.0001  # meta: inner learning rate alpha
meta_outer_every: 4  # meta: every n-th reference of a scene is an outer (validation) example
meta_batch: 1  # meta: tasks per meta-iteration and process (outer gradients averaged)
meta_learn_rates: false  # meta: learn one inner rate per parameter tensor (Meta-SGD, first-order), saved in the checkpoint for the adapter's meta_sgd optimiser
meta_rate_lr: 0.01  # meta_learn_rates: Adam rate on the log inner rates
meta_rate_range: 1e+02  # meta_learn_rates: rates stay within alpha / range .. alpha * range
freeze_confidence: false  # keep tau (the confidence net) fixed (finetune: always)
freeze_bn: true  # BatchNorm uses and keeps its running statistics
confidence_only: false  # self: train tau alone, every other weight (and BatchNorm) fixed
use_confidence_mask: true  # weight L_self by C_tau (false: no mask)
gamma_photo: 5  # L_self: photometric L1 weight
gamma_ssim: 1  # L_self: SSIM weight
gamma_smooth: 0.01  # L_self: smoothness weight
gamma_mask: 0.5  # L_self: -log(C_tau) regulariser weight
sup_loss: relative_l1  # supervised loss: l1 (depth units) | relative_l1 (|D - D_gt| / D_gt)
refine: true  # half-resolution depth refinement (added to --init weights without one; kept in weights that have one)
num_sources: 2  # source views per sample (N)
num_depths: 64  # depth hypotheses (D, multiple of 8)
depth_sampling: inverse_depth  # uniform_depth | inverse_depth
depth_min: 0.25  # fixed depth range start (0: the data's)
depth_max: 8e+01  # fixed depth range end (0: the data's)
per_sample_range: true  # each sample's own range inside depth_min..depth_max (recorded as the outer range)
range_jitter: 2  # widen each end of a training sample's range by a random factor in 1..this (1: off)
width: 320  # training image width (multiple of 32; 0: data's)
height: 256  # training image height (multiple of 32; 0: data's)
crop_width: 160  # training examples: random crop width (multiple of 32; 0: whole image)
crop_height: 128  # training examples: random crop height
cache_samples: true  # keep prepared samples in memory
augment_exposure: 0.3  # training draws: one gain for all views in e^-a..e^a (0: off)
augment_view_exposure: 0.05  # training draws: a further gain per view in e^-a..e^a (0: off)
augment_white_balance: 0.1  # training draws: a gain per colour channel in e^-a..e^a (0: off)
augment_blur: 1  # training draws: Gaussian blur of sigma up to this, pixels, half of the draws (0: off)
augment_noise: 0.02  # training draws: Gaussian noise of std up to this (images 0..1; 0: off)
val_every: 500  # steps between validations
val_samples: 32  # validation samples (0: all)
val_samples_per_source: 8  # validation samples of each validation dataset, each also scored on its own in val_sources.csv (0: val_samples over all)
abs_thresholds: [0.05, 0.1]  # 'within X' depth thresholds, e.g. [0.05, 0.1]
checkpoint_every: 200  # steps between checkpoints
log_every: 20  # steps between log lines
dist_check_every: 50  # several processes: steps between weight-equality checks (0: at checkpoints only)
seed: 3  # random seed (weights, sampling)
threads: 2  # intra-op threads (0: one per core)
device: cpu  # cpu | cuda | cuda:N
