#include "adaptive_mvs/learn/training_data.h"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <torch/nn/functional/padding.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/sample_transforms.h"
#include "adaptive_mvs/learn/train_config.h"
#include "adaptive_mvs/model/sample_tensors.h"

namespace adaptive_mvs {

DatasetConfig DatasetConfigFor(const TrainConfig& config) {
  DatasetConfig d;
  d.num_sources = config.num_sources;
  // With the data's own ranges the readers keep their own D (MVSNet: DEPTH_MIN + i * INTERVAL
  // for i < D would cut the range short for a smaller D); Get() resamples the full range.
  // per_sample_range: the readers give each sample's own range too (clipped in Get()).
  const bool fixed = config.depth_min > 0 && !config.per_sample_range;
  d.num_depths = fixed ? config.num_depths : 0;
  d.depth_sampling = config.depth_sampling_enum();
  d.depth_min = fixed ? config.depth_min : 0;
  d.depth_max = fixed ? config.depth_max : 0;
  return d;
}

void WidenDepthRange(TrainingExample* example, double near_factor, double far_factor,
                     DepthSampling sampling, double outer_min, double outer_max) {
  torch::Tensor& values = example->input.depth_values;  // [B,D]
  if (!values.defined() || (near_factor == 1 && far_factor == 1)) return;
  const torch::Tensor cpu = values.to(torch::kCPU, torch::kDouble).contiguous();
  const int64_t b = cpu.size(0), d = cpu.size(1);
  std::vector<torch::Tensor> rows;
  for (int64_t i = 0; i < b; ++i) {
    double lo = cpu[i][0].item<double>() / near_factor;
    double hi = cpu[i][d - 1].item<double>() * far_factor;
    if (outer_max > 0) {
      lo = std::max(lo, outer_min);
      hi = std::min(hi, outer_max);
    }
    const std::vector<double> planes = SampleDepthHypotheses(lo, hi, static_cast<int>(d), sampling);
    rows.push_back(torch::tensor(planes, torch::kDouble));
  }
  // A new tensor: the cached example's is shared.
  values = torch::stack(rows).to(values.options());
}

void CropExample(TrainingExample* example, int x, int y, int width, int height) {
  MvsInput& in = example->input;
  const int64_t H = in.images.size(3), W = in.images.size(4);
  if (x < 0 || y < 0 || x % 8 || y % 8 || width <= 0 || height <= 0 || width % 8 || height % 8 ||
      x + width > W || y + height > H) {
    throw std::invalid_argument("CropExample: window " + std::to_string(width) + "x" +
                                std::to_string(height) + " at " + std::to_string(x) + "," +
                                std::to_string(y) + " does not fit " + std::to_string(W) + "x" +
                                std::to_string(H) + " on the 8-pixel lattice");
  }
  in.images = in.images.slice(3, y, y + height).slice(4, x, x + width);
  torch::Tensor k = in.intrinsics.clone();
  k.select(-2, 0).select(-1, 2).sub_(x);
  k.select(-2, 1).select(-1, 2).sub_(y);
  in.intrinsics = k;
  auto crop_grid = [&](torch::Tensor& t, int stride) {  // [B,h,w]; pixel i on input pixel s i
    if (t.defined()) {
      t = t.slice(1, y / stride, (y + height) / stride).slice(2, x / stride, (x + width) / stride);
    }
  };
  crop_grid(example->depth_gt, 4);
  crop_grid(example->mask_gt, 4);
  crop_grid(example->depth_gt_fine, 2);
  crop_grid(example->mask_gt_fine, 2);
}

std::string ApplySourceOptions(const std::string& path, const std::string& spec,
                               DatasetConfig* config) {
  const size_t comma = path.find(',');
  if (comma == std::string::npos) return path;
  std::stringstream options(path.substr(comma + 1));
  std::string option;
  while (std::getline(options, option, ',')) {
    const size_t eq = option.find('=');
    const std::string key = option.substr(0, eq);
    const std::string value = eq == std::string::npos ? "" : option.substr(eq + 1);
    auto number = [&](const std::string& text) { return ParseNumberToken(spec, text, key); };
    if (eq == std::string::npos || value.empty()) {
      throw InputError(spec, "option '" + option + "' needs a value (key=value)");
    } else if (key == "first_frame") {
      config->rgbd.first_frame = static_cast<int>(number(value));
    } else if (key == "last_frame") {
      config->rgbd.last_frame = static_cast<int>(number(value));
    } else if (key == "frame_stride") {
      config->rgbd.frame_stride = static_cast<int>(number(value));
    } else if (key == "reference_stride") {
      config->rgbd.reference_stride = static_cast<int>(number(value));
    } else if (key == "min_frame_gap") {
      config->rgbd.min_frame_gap = static_cast<int>(number(value));
    } else if (key == "max_frame_gap") {
      config->rgbd.max_frame_gap = static_cast<int>(number(value));
    } else if (key == "color_intrinsics") {
      std::stringstream parts(value);
      std::string part;
      std::vector<double> v;
      while (std::getline(parts, part, '/')) v.push_back(number(part));
      if (v.size() != 4) {
        throw InputError(spec, "color_intrinsics needs fx/fy/cx/cy, e.g. 525/525/320/240");
      }
      config->rgbd.color_fx = v[0];
      config->rgbd.color_fy = v[1];
      config->rgbd.color_cx = v[2];
      config->rgbd.color_cy = v[3];
    } else if (key == "camera") {
      config->tum.camera = value;
    } else if (key == "undistort") {
      if (value != "true" && value != "false") {
        throw InputError(spec, "undistort needs true or false, found '" + value + "'");
      }
      config->tum.undistort = value == "true";
    } else if (key == "groundtruth_file") {
      config->tum.groundtruth_file = value;
    } else if (key == "min_parallax") {
      config->rgbd.min_parallax_deg = number(value);
    } else if (key == "max_parallax") {
      config->rgbd.max_parallax_deg = number(value);
    } else if (key == "depth_edges") {
      config->rgbd.depth_edge_threshold = number(value);
    } else if (key == "weight") {
      config->sample_weight = number(value);
    } else if (key == "scenes") {
      std::stringstream parts(value);
      std::string part;
      config->scenes.clear();
      while (std::getline(parts, part, '/')) config->scenes.push_back(part);
    } else {
      throw InputError(spec, "unknown dataset option '" + key +
                                 "'; known: first_frame, last_frame, frame_stride, "
                                 "reference_stride, min_frame_gap, max_frame_gap, "
                                 "color_intrinsics=fx/fy/cx/cy, camera, undistort, "
                                 "groundtruth_file, min_parallax, max_parallax, depth_edges, "
                                 "weight, scenes=a/b");
    }
  }
  config->Validate();
  return path.substr(0, comma);
}

TrainingExample StackExamples(const std::vector<TrainingExample>& examples) {
  TORCH_CHECK(!examples.empty(), "StackExamples: no examples");
  if (examples.size() == 1) return examples.front();
  TrainingExample out;
  std::vector<MvsInput> inputs;
  std::vector<torch::Tensor> depths, masks, depths_fine, masks_fine;
  bool gt = true, gt_fine = true;
  for (const auto& e : examples) {
    inputs.push_back(e.input);
    gt = gt && e.depth_gt.defined();
    gt_fine = gt_fine && e.depth_gt_fine.defined();
    if (gt) {
      depths.push_back(e.depth_gt);
      masks.push_back(e.mask_gt);
    }
    if (gt_fine) {
      depths_fine.push_back(e.depth_gt_fine);
      masks_fine.push_back(e.mask_gt_fine);
    }
    out.name += (out.name.empty() ? "" : " + ") + e.name;
  }
  out.input = StackInputs(inputs);
  if (gt) {
    out.depth_gt = torch::cat(depths, 0);
    out.mask_gt = torch::cat(masks, 0);
  }
  if (gt && gt_fine) {
    out.depth_gt_fine = torch::cat(depths_fine, 0);
    out.mask_gt_fine = torch::cat(masks_fine, 0);
  }
  return out;
}

TrainingData::TrainingData(const std::vector<std::string>& sources, const TrainConfig& config,
                           const torch::Device& device)
    : width_(config.width),
      height_(config.height),
      num_sources_(config.num_sources),
      num_depths_(config.num_depths),
      sampling_(config.depth_sampling_enum()),
      fixed_range_(config.depth_min > 0 && !config.per_sample_range),
      outer_min_(config.per_sample_range ? config.depth_min : 0),
      outer_max_(config.per_sample_range ? config.depth_max : 0),
      cache_(config.cache_samples),
      device_(device) {
  if (sources.empty()) throw InputError("training data", "no dataset given");
  const DatasetConfig dataset_config = DatasetConfigFor(config);
  for (const std::string& source : sources) {
    std::string format = "auto", path = source;
    const size_t colon = source.find(':');
    if (colon != std::string::npos && colon > 0 && source.find('/') > colon) {
      format = source.substr(0, colon);
      path = source.substr(colon + 1);
    }
    DatasetConfig per_source = dataset_config;
    path = ApplySourceOptions(path, source, &per_source);
    datasets_.push_back(OpenDataset(format, path, per_source));
    const size_t d = datasets_.size() - 1;
    std::map<std::string, std::vector<size_t>> by_scene;
    std::vector<std::string> order;
    for (size_t i = 0; i < datasets_[d]->size(); ++i) {
      const std::string sample_name = datasets_[d]->SampleName(i);
      const std::string scene = sample_name.substr(0, sample_name.find('/'));
      const std::string key = std::to_string(d) + ":" + scene;
      if (!by_scene.count(key)) order.push_back(key);
      by_scene[key].push_back(entries_.size());
      entries_.push_back({d, i, sample_name});
    }
    for (const auto& key : order) scenes_.push_back({key, by_scene[key]});
    const std::vector<std::string> scenes = datasets_[d]->scenes();
    dataset_names_.push_back(
        scenes.size() == 1 ? scenes.front()
                           : std::filesystem::path(path).lexically_normal().filename().string());
    if (dataset_names_.back().empty()) dataset_names_.back() = "dataset " + std::to_string(d);
    dataset_weights_.push_back(per_source.sample_weight);
    weighted_ = weighted_ || per_source.sample_weight != 1;
  }
  double total = 0;
  for (const Entry& e : entries_) {
    total += dataset_weights_[e.dataset];
    cumulative_weight_.push_back(total);
  }
}

size_t TrainingData::WeightedSample(double u) const {
  if (entries_.empty()) throw std::out_of_range("TrainingData::WeightedSample: no samples");
  const double target = std::clamp(u, 0.0, 1.0) * cumulative_weight_.back();
  const auto it = std::upper_bound(cumulative_weight_.begin(), cumulative_weight_.end(), target);
  return std::min(static_cast<size_t>(it - cumulative_weight_.begin()), entries_.size() - 1);
}

void AugmentImages(TrainingExample* example, const TrainConfig& config, std::mt19937_64& rng) {
  if (!config.augments()) return;
  torch::Tensor images = example->input.images;  // [B,V,3,H,W]
  const int64_t B = images.size(0), V = images.size(1), H = images.size(3), W = images.size(4);
  // 53 random bits as a double in [0, 1): the same on every standard library.
  auto unit = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  auto symmetric = [&](double a) { return a > 0 ? (2 * unit() - 1) * a : 0.0; };
  std::vector<float> gains(static_cast<size_t>(B * V * 3));
  for (int64_t b = 0; b < B; ++b) {
    const double exposure = std::exp(symmetric(config.augment_exposure));
    double balance[3];
    for (double& c : balance) c = std::exp(symmetric(config.augment_white_balance));
    for (int64_t v = 0; v < V; ++v) {
      const double view = std::exp(symmetric(config.augment_view_exposure));
      for (int c = 0; c < 3; ++c) {
        gains[static_cast<size_t>((b * V + v) * 3 + c)] =
            static_cast<float>(exposure * view * balance[c]);
      }
    }
  }
  const torch::Tensor gain =
      torch::from_blob(gains.data(), {B, V, 3, 1, 1}, torch::kFloat).clone().to(images.options());
  torch::Tensor out = images * gain;  // a new tensor: the cached example's stays as it was
  if (config.augment_blur > 0) {
    std::vector<torch::Tensor> views;
    torch::Tensor flat = out.reshape({B * V, 3, H, W});
    for (int64_t i = 0; i < B * V; ++i) {
      torch::Tensor view = flat[i].unsqueeze(0);  // [1,3,H,W]
      const bool blur = unit() < 0.5;
      const double sigma = unit() * config.augment_blur;
      if (blur && sigma > 0.25) {
        const int radius = std::min<int>(static_cast<int>(std::ceil(2.5 * sigma)),
                                         static_cast<int>(std::min(H, W) / 2 - 1));
        std::vector<float> taps;
        double sum = 0;
        for (int k = -radius; k <= radius; ++k) {
          taps.push_back(static_cast<float>(std::exp(-0.5 * k * k / (sigma * sigma))));
          sum += taps.back();
        }
        for (float& t : taps) t = static_cast<float>(t / sum);
        const int64_t n = static_cast<int64_t>(taps.size());
        const torch::Tensor kernel =
            torch::from_blob(taps.data(), {n}, torch::kFloat).clone().to(images.options());
        namespace F = torch::nn::functional;
        view = F::pad(view,
                      F::PadFuncOptions({radius, radius, radius, radius}).mode(torch::kReplicate));
        const torch::Tensor row = kernel.view({1, 1, 1, n}).expand({3, 1, 1, n}).contiguous();
        const torch::Tensor column = kernel.view({1, 1, n, 1}).expand({3, 1, n, 1}).contiguous();
        const std::vector<int64_t> one = {1, 1}, none = {0, 0};
        view = at::conv2d(view, row, c10::optional<at::Tensor>(), one, none, one, 3);
        view = at::conv2d(view, column, c10::optional<at::Tensor>(), one, none, one, 3);
      }
      views.push_back(view);
    }
    out = torch::cat(views, 0).reshape({B, V, 3, H, W});
  }
  if (config.augment_noise > 0) {
    const double sigma = unit() * config.augment_noise;
    auto generator = at::detail::createCPUGenerator(rng());
    const torch::Tensor noise =
        at::randn({B, V, 3, H, W}, generator, torch::TensorOptions().dtype(torch::kFloat));
    out = out + noise.to(images.options()) * sigma;
  }
  example->input.images = out.clamp(0, 1);
}

bool TrainingData::has_ground_truth(size_t i) { return Get(i).depth_gt.defined(); }

TrainingExample TrainingData::Get(size_t i) {
  if (i >= entries_.size()) throw std::out_of_range("TrainingData::Get: index out of range");
  if (cache_) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = cached_.find(i);
    if (it != cached_.end()) return it->second;
  }
  const Entry& e = entries_[i];
  MultiViewSample sample = datasets_[e.dataset]->Load(e.index);
  if (width_ > 0) {
    sample = ResizeSample(sample, width_, height_);
  } else {
    sample = MakeNetworkCompatible(sample);
  }
  if (outer_max_ > 0) {  // per_sample_range: the sample's own range inside the outer one
    const double lo = std::clamp(sample.depth_min, outer_min_, outer_max_);
    const double hi = std::clamp(sample.depth_max, outer_min_, outer_max_);
    if (!(hi > lo * 1.001)) {
      throw InputError(e.name, "its depth range " + std::to_string(sample.depth_min) + ".." +
                                   std::to_string(sample.depth_max) +
                                   " m lies outside depth_min..depth_max " +
                                   std::to_string(outer_min_) + ".." + std::to_string(outer_max_) +
                                   " m; widen them or leave this scene out");
    }
    sample.depth_min = lo;
    sample.depth_max = hi;
  }
  if (!fixed_range_ || static_cast<int>(sample.depth_hypotheses.size()) != num_depths_) {
    sample.depth_hypotheses =
        SampleDepthHypotheses(sample.depth_min, sample.depth_max, num_depths_, sampling_);
  }
  TrainingExample ex;
  ex.name = e.name;
  ex.input = SampleToInput(sample, num_sources_, device_);
  const int64_t h = ex.input.images.size(3) / 4, w = ex.input.images.size(4) / 4;
  auto [depth, mask] = GroundTruthOnDepthGrid(sample, h, w, device_);
  if (depth.defined()) {
    ex.depth_gt = depth;
    ex.mask_gt = mask > 0.5;
    auto [depth_fine, mask_fine] = GroundTruthOnDepthGrid(sample, 2 * h, 2 * w, device_);
    ex.depth_gt_fine = depth_fine;
    ex.mask_gt_fine = mask_fine > 0.5;
  }
  if (cache_) {
    std::lock_guard<std::mutex> lock(mutex_);
    const size_t gt_values = ex.depth_gt.defined() ? 2 * 5 * ex.depth_gt.numel() : 0;  // both grids
    const size_t bytes = (ex.input.images.numel() + gt_values) * sizeof(float);
    if (cached_bytes_ + bytes <= kMaxCacheBytes) {
      cached_.emplace(i, ex);
      cached_bytes_ += bytes;
    }
  }
  return ex;
}

std::string TrainingData::Describe() const {
  std::ostringstream s;
  for (size_t d = 0; d < datasets_.size(); ++d) {
    s << "  [" << d << "] " << datasets_[d]->Describe() << "\n";
    for (const auto& line : datasets_[d]->skipped()) s << "      skipped: " << line << "\n";
  }
  s << "  " << entries_.size() << " samples in " << scenes_.size() << " scenes, prepared at "
    << (width_ > 0 ? std::to_string(width_) + "x" + std::to_string(height_)
                   : std::string("the data's size (cropped to multiples of 32)"));
  return s.str();
}

}  // namespace adaptive_mvs
