// Samples of one or more datasets prepared for training: resized to the training size, turned
// into network tensors with the ground truth on the depth grid (and on the refinement's
// half-resolution grid), optionally cached, and grouped by
// scene so that meta-learning can draw one task per scene.
#pragma once

#include <torch/types.h>

#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <vector>

#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {

struct TrainConfig;

struct TrainingExample {
  std::string name;        // "<dataset scene>/ref <id>"
  MvsInput input;          // [1,V,...]
  torch::Tensor depth_gt;  // [1,h,w] on the depth grid; undefined without ground truth
  torch::Tensor mask_gt;   // [1,h,w] bool
  // The same on the refined depth's half-resolution grid, [1,2h,2w] (model/refine_net.h).
  torch::Tensor depth_gt_fine;
  torch::Tensor mask_gt_fine;
  // Self-training target (online adaptation, OnlineAdapterConfig::selftrain_weight): depth that
  // agrees across keyframes of the map, on the depth grid [1,h,w], and where it is set [1,h,w]
  // bool; undefined when the window has none. Never ground truth.
  torch::Tensor depth_target;
  torch::Tensor mask_target;
  // The part of mask_target that planes through the targets filled (selftrain_plane_fill),
  // [1,h,w] bool; undefined without. For the statistics and the audit only.
  torch::Tensor mask_target_plane;
};

// Examples stacked into one batch (equal sizes).
TrainingExample StackExamples(const std::vector<TrainingExample>& examples);

class TrainingData {
 public:
  // Opens every "FORMAT:PATH[,key=value...]" or "PATH" (format detected) in `sources` with the
  // data settings of `config` (see ApplySourceOptions). Throws InputError when a dataset cannot be
  // opened or none has samples.
  TrainingData(const std::vector<std::string>& sources, const TrainConfig& config,
               const torch::Device& device);

  size_t size() const { return entries_.size(); }
  // Scene keys ("<source index>:<scene>") with their sample indices, in a fixed order.
  const std::vector<std::pair<std::string, std::vector<size_t>>>& scenes() const { return scenes_; }
  const std::string& name(size_t i) const { return entries_.at(i).name; }
  bool has_ground_truth(size_t i);
  // Loads (or returns the cached) example i. Thread-safe.
  TrainingExample Get(size_t i);
  // One paragraph per dataset.
  std::string Describe() const;

  // Datasets (sources) in the order given, and which one holds sample i.
  size_t num_datasets() const { return datasets_.size(); }
  size_t dataset_of(size_t i) const { return entries_.at(i).dataset; }
  // The dataset's name for logs: its scene when it has one, else its folder's name.
  const std::string& dataset_name(size_t d) const { return dataset_names_.at(d); }
  // Draw weight of the dataset's samples (the source option weight=, default 1).
  double dataset_weight(size_t d) const { return dataset_weights_.at(d); }
  // Whether any source set a weight other than 1.
  bool weighted() const { return weighted_; }
  // The sample whose share of the total weight holds u in [0, 1) (each sample weighs its
  // dataset's weight).
  size_t WeightedSample(double u) const;

 private:
  struct Entry {
    size_t dataset;
    size_t index;
    std::string name;
  };
  std::vector<std::unique_ptr<MultiViewDataset>> datasets_;
  std::vector<Entry> entries_;
  std::vector<std::pair<std::string, std::vector<size_t>>> scenes_;
  std::vector<std::string> dataset_names_;
  std::vector<double> dataset_weights_;
  std::vector<double> cumulative_weight_;  // per entry: the weights up to and including it
  bool weighted_ = false;
  int width_, height_, num_sources_, num_depths_;
  DepthSampling sampling_;
  bool fixed_range_;
  double outer_min_, outer_max_;  // per_sample_range: each sample's range is clipped to these
  // Prepared samples are kept until they fill this much memory; the rest are loaded each time.
  static constexpr size_t kMaxCacheBytes = size_t{4} << 30;
  size_t cached_bytes_ = 0;
  bool cache_;
  torch::Device device_;
  std::mutex mutex_;
  std::map<size_t, TrainingExample> cached_;
};

// Widens the hypotheses of every batch element to [first / near_factor, last * far_factor]
// (inside outer_min..outer_max when outer_max > 0), resampled in `sampling` with the same D.
// Replaces example->input.depth_values (cached examples share theirs).
void WidenDepthRange(TrainingExample* example, double near_factor, double far_factor,
                     DepthSampling sampling, double outer_min = 0, double outer_max = 0);

// Crops every view of the example to the window [x, x + width) x [y, y + height) of its
// images (x, y multiples of 8), the intrinsics shifted with it, the ground truth on both
// depth grids cropped to match. Throws std::invalid_argument for a window outside the images.
void CropExample(TrainingExample* example, int x, int y, int width, int height);

// Photometric augmentation of a training example's images as TrainConfig's augment_* fields
// describe, with values drawn from `rng`. Replaces example->input.images (cached examples share
// theirs); a no-op when every augment_* field is 0.
void AugmentImages(TrainingExample* example, const TrainConfig& config, std::mt19937_64& rng);

// Reader options appended to a dataset path after commas, e.g.
// "/data/redkitchen,first_frame=0,last_frame=599,color_intrinsics=525/525/320/240": applies them
// to *config and returns the bare path. Throws InputError naming `spec` for an unknown key.
std::string ApplySourceOptions(const std::string& path, const std::string& spec,
                               DatasetConfig* config);

// The DatasetConfig a TrainConfig implies (sources, D, sampling, range).
DatasetConfig DatasetConfigFor(const TrainConfig& config);

}  // namespace adaptive_mvs
