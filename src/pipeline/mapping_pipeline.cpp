#include "adaptive_mvs/pipeline/mapping_pipeline.h"

#include <ATen/Parallel.h>
#include <torch/cuda.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <thread>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/sample_transforms.h"
#include "adaptive_mvs/fusion/plane_fill.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/learn/online_adapter.h"
#include "adaptive_mvs/learn/worker_thread.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/forward_path.h"
#include "adaptive_mvs/model/fused_mvs_net.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "adaptive_mvs/pipeline/depth_upsampling.h"

namespace adaptive_mvs {
namespace {

torch::Device ResolveDevice(const std::string& name) {
  if (name == "auto") {
    return torch::cuda::is_available() ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
  }
  torch::Device device(torch::kCPU);
  try {
    device = torch::Device(name);
  } catch (const std::exception&) {
    throw InputError("device", "unknown device '" + name + "' (use auto, cpu, cuda or cuda:N)");
  }
  if (device.is_cuda() && !torch::cuda::is_available()) {
    throw InputError("device", "'" + name +
                                   "' asked for, but this LibTorch build or machine has "
                                   "no CUDA device; use device: cpu or auto");
  }
  return device;
}

cv::Mat TensorToRgb8(const torch::Tensor& chw) {  // [3,h,w] in [0,1] -> CV_8UC3 RGB
  const torch::Tensor c = (chw.to(torch::kCPU, torch::kFloat).clamp(0, 1) * 255.0)
                              .round()
                              .to(torch::kUInt8)
                              .permute({1, 2, 0})
                              .contiguous();
  return cv::Mat(static_cast<int>(c.size(0)), static_cast<int>(c.size(1)), CV_8UC3,
                 c.data_ptr<uint8_t>())
      .clone();
}

double MedianValid(const cv::Mat& depth) {
  std::vector<float> v;
  v.reserve(depth.total());
  for (auto it = depth.begin<float>(); it != depth.end<float>(); ++it) {
    if (std::isfinite(*it) && *it > 0) v.push_back(*it);
  }
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

double Ms(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

struct KeyframeEntry {
  int64_t id = -1;
  StampNs stamp_ns = 0;
  std::string frame_id;
  cv::Mat image;  // network input size
  PinholeCamera camera;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  cv::Mat depth_gt;                        // network input size, or empty
  std::shared_ptr<const DepthView> depth;  // set once inferred (worker thread, under mutex_)
  int64_t segment = 0;                     // poses since the last jump (never paired across)
  double near_end = 0, far_end = 0;        // of its hypotheses (RangeHistoryView), with depth
};

// The hypotheses of one window and how they were chosen.
struct WindowRange {
  std::vector<double> hypotheses;
  std::string source;
  bool scene_fit = false;  // scene mode: fitted (true) or the wide first pass (false)
  double median = 0;       // the history's median depth in the reference; 0 = unknown
};

struct Job {
  std::shared_ptr<KeyframeEntry> reference;
  std::vector<std::shared_ptr<KeyframeEntry>> neighbours;  // best first
  int adaptation_neighbours = 0;  // the first this many also form the adaptation window
};

class MappingPipeline::Impl {
 public:
  explicit Impl(Config config) : config_(std::move(config)), selector_(config_.keyframes) {
    config_.Validate();
    device_ = ResolveDevice(config_.device);
    if (!std::filesystem::exists(config_.model_path)) {
      throw InputError(config_.model_path,
                       "model file not found (model_path); the default "
                       "weights are models/adaptive_mvs_default.pt");
    }
    model_ = LoadCheckpoint(config_.model_path, device_, &info_);
    model_->eval();
    for (auto& p : model_->parameters(true)) p.set_requires_grad(false);
    const MvsNetConfig& mc = info_.config;
    config_.depth_range.planes = ResolvePlanes(config_.depth_range.planes, mc.per_sample_range);
    const int d = config_.num_depths > 0 ? config_.num_depths : mc.num_depths;
    const DepthSampling sampling = config_.depth_sampling.empty()
                                       ? mc.depth_sampling
                                       : ParseDepthSampling(config_.depth_sampling);
    // Explicit depth_min / depth_max fix the range; otherwise the checkpoint's is the outer
    // limit of the scene-fitted ranges (and the range itself in the checkpoint mode).
    double dmin = config_.depth_min, dmax = config_.depth_max;
    range_mode_ = config_.depth_range.mode;
    if (dmin > 0 && dmax > 0) {
      range_mode_ = "fixed";
    } else {
      dmin = mc.depth_min;
      dmax = mc.depth_max;
    }
    if (!(dmin > 0 && dmax > dmin)) {
      throw InputError(config_.model_path,
                       "the checkpoint has no depth range; set depth_min and "
                       "depth_max");
    }
    num_depths_ = d;
    sampling_ = sampling;
    hypotheses_ = SampleDepthHypotheses(dmin, dmax, d, sampling);
    map_ = std::make_unique<IncrementalMap>(config_.map);
    adapter_ = std::make_unique<OnlineAdapter>(config_.adaptation, *model_, info_, device_);
    adapter_->SetPublishCallback([this](std::shared_ptr<const WeightSet> w) {
      WeightsCallback cb;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        cb = weights_cb_;
      }
      if (cb) cb(w);
    });
    scene_depth_ = config_.windows.scene_depth;
  }

  ~Impl() { Stop(); }

  void Start() {
    if (worker_.joinable()) return;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = false;
    }
    adapter_->Start();
    worker_ = std::thread([this] { WorkerLoop(); });
  }

  void RequestStop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
      queue_.clear();
    }
    cv_.notify_all();
    // Releases a worker waiting in Grant; the step in progress finishes.
    adapter_->SetEnabled(false);
  }

  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
      queue_.clear();
    }
    cv_.notify_all();
    // The adapter first: an offline ("block") worker may be waiting in Grant for its steps.
    adapter_->Stop();
    if (worker_.joinable()) worker_.join();
  }

  bool AddFrame(const Frame& frame) {
    try {
      frame.Check("frame at " + std::to_string(StampSeconds(frame.stamp_ns)) + " s");
    } catch (const InputError&) {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.frames_received;
      ++stats_.frames_rejected;
      throw;
    }
    std::unique_lock<std::mutex> lock(mutex_);
    ++stats_.frames_received;
    if (PoseJumped(frame)) {
      // A new segment: nothing from before the jump is paired with what follows.
      ++segment_;
      keyframes_.clear();
      selector_.Reset();
      if (config_.keyframes.map_reset_on_jump) {
        std::lock_guard<std::mutex> map_lock(map_reset_mutex_);
        map_->Clear();
        map_segment_ = segment_;
      }
    }
    if (!selector_.Accept(frame)) return false;
    auto entry = Prepare(frame);
    entry->id = stats_.keyframes++;
    entry->segment = segment_;
    // Neighbours among the keyframes kept so far (the reference is the newest keyframe).
    std::vector<PosedView> candidates;
    const std::vector<std::shared_ptr<KeyframeEntry>> entries(keyframes_.begin(), keyframes_.end());
    for (const auto& k : entries) candidates.push_back({k->id, k->camera, k->T_world_cam});
    keyframes_.push_back(entry);
    while (static_cast<int>(keyframes_.size()) > config_.windows.max_keyframes) {
      keyframes_.pop_front();
    }
    const int n =
        std::max(config_.windows.inference_neighbours, config_.windows.adaptation_neighbours);
    const auto chosen = SelectNeighbours({entry->id, entry->camera, entry->T_world_cam}, candidates,
                                         n, scene_depth_, config_.windows);
    if (chosen.empty()) {
      ++stats_.keyframes_without_neighbours;
      return true;
    }
    Job job;
    job.reference = entry;
    for (const auto& [index, score] : chosen) job.neighbours.push_back(entries[index]);
    job.adaptation_neighbours = std::min<int>(config_.windows.adaptation_neighbours,
                                              static_cast<int>(job.neighbours.size()));
    if (static_cast<int>(queue_.size()) >= config_.inference_queue_size) {
      if (config_.queue_policy == "block") {
        cv_.wait(lock, [&] {
          return stop_ || static_cast<int>(queue_.size()) < config_.inference_queue_size;
        });
        if (stop_) return true;
      } else {
        queue_.pop_front();
        ++stats_.keyframes_dropped;
      }
    }
    queue_.push_back(std::move(job));
    cv_.notify_all();
    return true;
  }

  void Flush() {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [&] { return stop_ || !worker_.joinable() || (queue_.empty() && !busy_); });
    }
    adapter_->WaitIdle();
  }

  PipelineStats Stats() const {
    PipelineStats s;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      s = stats_;
      s.queued = static_cast<int>(queue_.size());
    }
    s.map = map_->stats();
    s.adaptation = adapter_->stats();
    return s;
  }

  Config config_;
  torch::Device device_{torch::kCPU};
  CheckpointInfo info_;
  AdaptiveMvsNet model_{nullptr};
  std::unique_ptr<FusedMvsNet> fast_net_;  // fast_inference: the serving weights on the fast path
  std::vector<double> hypotheses_;  // fixed / checkpoint range; the outer limit of scene ranges
  std::string range_mode_;          // scene | checkpoint | fixed (depth_min/depth_max set)
  int num_depths_ = 0;
  DepthSampling sampling_ = DepthSampling::kUniformInverseDepth;
  std::unique_ptr<IncrementalMap> map_;
  std::unique_ptr<OnlineAdapter> adapter_;
  KeyframeSelector selector_;
  std::atomic<int> input_width_{0}, input_height_{0};  // read from any thread
  OutputCallback output_cb_;
  WeightsCallback weights_cb_;

 private:
  // The frame at the network's input size (scaled to fit, cropped to multiples of 32).
  std::shared_ptr<KeyframeEntry> Prepare(const Frame& frame) {
    MultiViewSample s;
    s.scene = "live";
    s.name = "frame";
    ViewData v;
    v.image = frame.image;
    v.camera = frame.camera;
    v.T_world_cam = frame.T_world_cam;
    s.views.push_back(v);
    s.depth_hypotheses = hypotheses_;
    s.depth_min = hypotheses_.front();
    s.depth_max = hypotheses_.back();
    if (!frame.depth_gt.empty()) {
      s.depth_gt = frame.depth_gt;
      s.mask_gt = frame.depth_gt > 0;
    }
    NetworkSizeConfig size;
    size.max_width = config_.max_input_width;
    size.max_height = config_.max_input_height;
    const MultiViewSample r = MakeNetworkCompatible(s, size);
    auto e = std::make_shared<KeyframeEntry>();
    e->stamp_ns = frame.stamp_ns;
    e->frame_id = frame.frame_id;
    e->image = r.views[0].image;
    e->camera = r.views[0].camera;
    e->T_world_cam = r.views[0].T_world_cam;
    e->depth_gt = r.depth_gt;
    input_width_ = e->image.cols;
    input_height_ = e->image.rows;
    return e;
  }

  MultiViewSample WindowSample(const Job& job, int num_neighbours,
                               const std::vector<double>& hypotheses) const {
    MultiViewSample s;
    s.scene = "live";
    s.name = "keyframe " + std::to_string(job.reference->id);
    auto add = [&](const KeyframeEntry& k) {
      ViewData v;
      v.id = static_cast<int>(k.id);
      v.image = k.image;
      v.camera = k.camera;
      v.T_world_cam = k.T_world_cam;
      s.views.push_back(v);
    };
    add(*job.reference);
    for (int i = 0; i < num_neighbours; ++i) add(*job.neighbours[i]);
    s.depth_hypotheses = hypotheses;
    s.depth_min = hypotheses.front();
    s.depth_max = hypotheses.back();
    return s;
  }

  // The window's hypotheses (DepthRangeConfig): in the scene mode fitted to what the nearest
  // inferred keyframes predicted, seen from the reference; the checkpoint's range while there
  // is no such history or it does not cover the view.
  WindowRange ChooseRange(const Job& job) {
    WindowRange r;
    if (range_mode_ != "scene") {
      r.hypotheses = hypotheses_;
      r.source = range_mode_;
      return r;
    }
    const DepthRangeConfig& rc = config_.depth_range;
    const KeyframeEntry& ref = *job.reference;
    std::vector<std::shared_ptr<const DepthView>> views;  // kept alive beyond the lock
    std::vector<RangeHistoryView> history;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const Eigen::Vector3d c = ref.T_world_cam.translation();
      std::vector<std::pair<double, const KeyframeEntry*>> candidates;
      for (const auto& k : keyframes_) {
        if (k.get() == &ref || !k->depth) continue;
        const double distance = (k->T_world_cam.translation() - c).norm();
        if (distance > rc.max_distance) continue;
        const bool neighbour = std::any_of(job.neighbours.begin(), job.neighbours.end(),
                                           [&](const auto& n) { return n == k; });
        candidates.push_back({neighbour ? -1.0 : distance, k.get()});  // neighbours first
      }
      std::stable_sort(candidates.begin(), candidates.end(),
                       [](const auto& a, const auto& b) { return a.first < b.first; });
      for (const auto& [distance, k] : candidates) {
        if (static_cast<int>(views.size()) >= rc.history_keyframes) break;
        views.push_back(k->depth);
        history.push_back({views.back().get(), k->near_end, k->far_end});
      }
    }
    const DepthRangeFit fit =
        FitDepthRangeFromHistory(ref.camera.ScaledForStride(4), ref.T_world_cam, history, rc,
                                 hypotheses_.front(), hypotheses_.back());
    r.median = fit.median;
    if (fit.fitted) {
      r.hypotheses = FittedHypotheses(fit.depth_min, fit.depth_max, hypotheses_, sampling_, rc);
      r.source = "scene";
      r.scene_fit = true;
    } else {
      r.hypotheses = hypotheses_;
      r.source = "checkpoint (" + fit.reason + ")";
    }
    return r;
  }

  void WorkerLoop() {
    at::set_num_threads(config_.inference_threads > 0
                            ? config_.inference_threads
                            : static_cast<int>(std::thread::hardware_concurrency()));
    const WorkerStream stream(device_);  // CUDA: forward passes on a stream of their own
    while (true) {
      Job job;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
        if (stop_) return;
        job = std::move(queue_.front());
        queue_.pop_front();
        busy_ = true;
      }
      cv_.notify_all();
      try {
        Process(job);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mutex_);
        stats_.last_error =
            std::string("keyframe ") + std::to_string(job.reference->id) + ": " + e.what();
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        busy_ = false;
      }
      cv_.notify_all();
    }
  }

  static void SetRangeFields(const WindowRange& range, double parallax, double scene_depth,
                             KeyframeOutput* o) {
    o->depth_hypotheses = range.hypotheses;
    o->depth_min = range.hypotheses.front();
    o->depth_max = range.hypotheses.back();
    o->depth_range_source = range.source;
    o->parallax_deg = parallax;
    o->scene_depth = scene_depth;
  }

  void CountRange(const WindowRange& range) {  // under mutex_
    if (range_mode_ == "scene") ++(range.scene_fit ? stats_.ranges_fitted : stats_.ranges_wide);
    stats_.last_depth_min = range.hypotheses.front();
    stats_.last_depth_max = range.hypotheses.back();
    stats_.last_depth_range_source = range.source;
  }

  // What every output of the window's reference carries, on the grid of `stride` input pixels.
  void SetKeyframeFields(const Job& job, int stride, KeyframeOutput* o) const {
    const KeyframeEntry& ref = *job.reference;
    o->keyframe_id = ref.id;
    o->stamp_ns = ref.stamp_ns;
    o->frame_id = ref.frame_id;
    o->T_world_cam = ref.T_world_cam;
    o->image = ref.image;
    o->camera = ref.camera.ScaledForStride(stride);
    if (!ref.depth_gt.empty()) o->depth_gt = SampleOnGrid(ref.depth_gt, 4 / stride);
    o->weights_version = weights_version_;
    for (const auto& n : job.neighbours) o->neighbour_ids.push_back(n->id);
  }

  // A window without parallax: published with no valid depth and counted, with the reason.
  // It gives no depth to the map, to later windows' ranges and consistency tests, or to the
  // adapter (its photometric loss would not constrain depth either); the keyframe itself stays
  // a neighbour candidate.
  void Withhold(const Job& job, const WindowRange& range, const WindowParallax& parallax,
                double scene_depth) {
    const KeyframeEntry& ref = *job.reference;
    // The grid Process publishes on (the refined depth's, stride 2, or finer).
    const int stride =
        OutputStride(config_.output.upsample_factor, model_->config().refine ? 2 : 4);
    KeyframeOutput o;
    SetKeyframeFields(job, stride, &o);
    o.depth = cv::Mat::zeros(ref.image.rows / stride, ref.image.cols / stride, CV_32FC1);
    o.confidence = cv::Mat::zeros(o.depth.size(), CV_32FC1);
    SetRangeFields(range, parallax.median_deg, scene_depth, &o);
    std::ostringstream why;
    why.precision(2);
    why << std::fixed << "no parallax: half of the view triangulates under " << parallax.median_deg
        << " deg at " << scene_depth << " m (min_parallax_deg " << config_.windows.min_parallax_deg
        << "; " << std::lround(100 * (1 - parallax.seen_fraction)) << " % seen by no neighbour)";
    o.withheld = why.str();
    OutputCallback cb;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.keyframes_withheld;
      stats_.last_withheld = "keyframe " + std::to_string(ref.id) + ": " + o.withheld;
      CountRange(range);
      cb = output_cb_;
    }
    if (cb) cb(o);
  }

  // The parallax of the reference against its first `count` neighbours at `scene_depth`.
  static WindowParallax ParallaxOf(const Job& job, int count, double scene_depth) {
    std::vector<PosedCamera> sources;
    for (int i = 0; i < count; ++i) {
      sources.push_back({job.neighbours[i]->camera, job.neighbours[i]->T_world_cam});
    }
    const KeyframeEntry& ref = *job.reference;
    return MeasureWindowParallax({ref.camera, ref.T_world_cam}, sources, scene_depth);
  }

  // One keyframe on the inference worker: hypotheses and parallax test, then inference, the
  // map, the published output and the adaptation window.
  void Process(const Job& job) {
    const int num_inference =
        std::min(static_cast<int>(job.neighbours.size()), config_.windows.inference_neighbours);
    const WindowRange range = ChooseRange(job);
    // Parallax at the scene's depth: the history's median seen from the reference, else the
    // latest prediction's (or the configured guess before any).
    double scene_depth = range.median;
    if (!(scene_depth > 0)) {
      std::lock_guard<std::mutex> lock(mutex_);
      scene_depth = scene_depth_;
    }
    const WindowParallax wp = ParallaxOf(job, num_inference, scene_depth);
    if (config_.windows.min_parallax_deg > 0 && wp.median_deg < config_.windows.min_parallax_deg) {
      Withhold(job, range, wp, scene_depth);
      return;
    }
    SwapInServingWeights();
    KeyframeOutput o;
    const InferredDepth inferred = Infer(job, num_inference, range, &o.inference_ms);
    o.map_update = StoreAndIntegrate(job, range, inferred);
    Publish(job, range, wp.median_deg, scene_depth, inferred, &o);
    QueueAdaptationWindow(job, range, scene_depth);
  }

  // New serving weights are swapped in between two forward passes: the adapter publishes
  // immutable copies, so a forward pass never sees half an update.
  void SwapInServingWeights() {
    const std::shared_ptr<const WeightSet> serving = adapter_->serving();
    const ForwardPath path = ChooseForwardPath(config_.fast_inference, /*half_precision=*/false);
    if (serving->version == weights_version_ && (path == ForwardPath::kReference || fast_net_))
      return;
    LoadWeights(*serving, *model_);
    // CUDA: the copy is done before the adapter may free or reuse the published tensors.
    SynchronizeCurrentStream(device_);
    weights_version_ = serving->version;
    fast_net_ = MakeFastNet(*model_, path);
  }

  // The network's finest depth of one window and its confidence, on the network's grid.
  struct InferredDepth {
    cv::Mat depth, confidence;  // CV_32FC1
    int stride = 4;             // of their grid: 2 with the refinement, else 4
    torch::Tensor reference;    // [3,H,W] the reference image as the network saw it
  };

  InferredDepth Infer(const Job& job, int num_inference, const WindowRange& range,
                      double* inference_ms) {
    const auto t0 = std::chrono::steady_clock::now();
    const MultiViewSample sample = WindowSample(job, num_inference, range.hypotheses);
    const MvsInput input = SampleToInput(sample, -1, device_);
    const MvsOutput out = InferenceForward(fast_net_.get(), *model_, input);
    InferredDepth d;
    // The finest depth: the refinement's (stride 2) when the weights have one, else stride 4.
    d.stride = out.finest_stride();
    d.depth = MapTensorToMat(out.finest_depth()[0]);
    d.confidence = MapTensorToMat(out.finest_confidence()[0]);
    d.reference = input.images.select(1, 0)[0];
    *inference_ms = Ms(t0);
    return d;
  }

  // Keeps the keyframe's depth (for its later neighbours' consistency tests and the scene
  // depth) and fuses it into the map against its already inferred neighbours.
  IntegrationResult StoreAndIntegrate(const Job& job, const WindowRange& range,
                                      const InferredDepth& d) {
    const KeyframeEntry& ref = *job.reference;
    auto view = std::make_shared<DepthView>();
    view->id = static_cast<int>(ref.id);
    view->depth = d.depth;
    view->confidence = d.confidence;
    view->colors = TensorToRgb8(DownsampleToGrid(d.reference.unsqueeze(0), d.stride)[0]);
    view->camera = ref.camera.ScaledForStride(d.stride);
    view->T_world_cam = ref.T_world_cam;
    view->image_width = ref.image.cols;
    view->image_height = ref.image.rows;
    std::vector<std::shared_ptr<const DepthView>> neighbour_depths;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      job.reference->depth = view;
      job.reference->near_end = range.hypotheses[1];
      job.reference->far_end = range.hypotheses[range.hypotheses.size() - 2];
      for (const auto& n : job.neighbours) {
        if (n->depth) neighbour_depths.push_back(n->depth);
      }
      const double median = MedianValid(d.depth);
      if (median > 0) scene_depth_ = median;
    }
    if (!config_.integrate_map || neighbour_depths.empty()) return {};
    std::vector<const DepthView*> ptrs;
    for (const auto& n : neighbour_depths) ptrs.push_back(n.get());
    // A keyframe from before a jump that cleared the map (still queued then) stays out; the
    // clear waits for an integration in progress.
    std::lock_guard<std::mutex> map_lock(map_reset_mutex_);
    if (job.reference->segment < map_segment_) return {};
    return map_->Integrate(*view, ptrs);
  }

  // What is published: at the output resolution, low-confidence depth invalid, the cloud of
  // the confident pixels; then the counters and the output callback.
  void Publish(const Job& job, const WindowRange& range, double parallax, double scene_depth,
               const InferredDepth& d, KeyframeOutput* out) {
    KeyframeOutput& o = *out;
    const KeyframeEntry& ref = *job.reference;
    const PipelineOutputConfig& oc = config_.output;
    const int stride = OutputStride(oc.upsample_factor, d.stride);  // of what is published
    const int f = d.stride / stride;  // the upsampling of the network's map
    SetKeyframeFields(job, stride, &o);
    o.depth = f == 1                    ? d.depth.clone()
              : oc.upsample == "guided" ? UpsampleGuided(d.depth, ref.image, f)
                                        : UpsampleBilinear(d.depth, f);
    o.confidence = UpsampleBilinear(d.confidence, f);
    SetRangeFields(range, parallax, scene_depth, &o);
    const cv::Mat colors = SampleOnGrid(ref.image, 4 / stride);
    for (int y = 0; y < o.depth.rows; ++y) {
      for (int x = 0; x < o.depth.cols; ++x) {
        float& depth = o.depth.at<float>(y, x);
        const float c = o.confidence.at<float>(y, x);
        if (!(depth > 0) || c < oc.depth_min_confidence) {
          depth = 0;
          continue;
        }
        if (c <= oc.cloud_min_confidence) continue;
        o.cloud.points.push_back(o.camera.Backproject(x, y, depth).cast<float>());
        const cv::Vec3f rgb = colors.at<cv::Vec3f>(y, x);
        o.cloud.colors.push_back(
            {static_cast<uint8_t>(std::lround(std::clamp(rgb[0], 0.f, 1.f) * 255)),
             static_cast<uint8_t>(std::lround(std::clamp(rgb[1], 0.f, 1.f) * 255)),
             static_cast<uint8_t>(std::lround(std::clamp(rgb[2], 0.f, 1.f) * 255))});
        o.cloud.confidence.push_back(c);
      }
    }
    OutputCallback cb;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.inferences;
      CountRange(range);
      stats_.last_inference_ms = o.inference_ms;
      stats_.mean_inference_ms +=
          (o.inference_ms - stats_.mean_inference_ms) / static_cast<double>(stats_.inferences);
      stats_.weights_version = weights_version_;
      cb = output_cb_;
    }
    if (cb) cb(o);
  }

  // The adaptation window: the reference with its best adaptation_neighbours neighbours.
  // Windows still waiting for their loss views are dropped while adaptation is off: once it
  // is on again, keyframes from after the pause must not become loss views of older windows.
  void QueueAdaptationWindow(const Job& job, const WindowRange& range, double scene_depth) {
    if (!adapter_->enabled()) pending_windows_.clear();
    if (job.adaptation_neighbours <= 0 || !adapter_->enabled()) return;
    const OnlineAdapterConfig& ac = config_.adaptation;
    if (ac.min_parallax_deg > 0) {
      // The adaptation neighbours' own parallax (they may be fewer than inference's).
      const double ap = ParallaxOf(job, job.adaptation_neighbours, scene_depth).median_deg;
      if (!(ap >= ac.min_parallax_deg)) {
        std::ostringstream why;
        why << std::fixed;
        why.precision(2);
        why << "keyframe " << job.reference->id << " not adapted on: its window triangulates under "
            << ap << " deg (adaptation_min_parallax_deg " << ac.min_parallax_deg << ")";
        adapter_->SkipWindow(why.str());
        return;
      }
    }
    if (ac.loss_views == 0) {
      AddAdaptationWindow(job, range.hypotheses, {});
      return;
    }
    // Loss views: a window waits for the next loss_views keyframes that pass this test; they
    // are warped for its loss only. The network never matched them, and their pose errors
    // are not those of the reference's earlier neighbours that its depth fits. Windows from
    // before a pose jump never get loss views from after it.
    while (!pending_windows_.empty() &&
           pending_windows_.front().job.reference->segment != job.reference->segment) {
      pending_windows_.pop_front();
    }
    pending_windows_.push_back({job, range.hypotheses});
    while (static_cast<int>(pending_windows_.size()) > ac.loss_views) {
      const PendingWindow p = std::move(pending_windows_.front());
      pending_windows_.pop_front();
      std::vector<std::shared_ptr<KeyframeEntry>> later;
      for (const PendingWindow& q : pending_windows_) later.push_back(q.job.reference);
      AddAdaptationWindow(p.job, p.hypotheses, later);
    }
  }

  // Adds the adaptation window of `job` (its reference and adaptation neighbours; `loss_views`
  // after them, warped for the loss only) to the adapter and grants its steps.
  void AddAdaptationWindow(const Job& job, const std::vector<double>& hypotheses,
                           const std::vector<std::shared_ptr<KeyframeEntry>>& loss_views) {
    const OnlineAdapterConfig& ac = config_.adaptation;
    const KeyframeEntry& ref = *job.reference;
    TrainingExample window;
    MultiViewSample a = WindowSample(job, job.adaptation_neighbours, hypotheses);
    for (const auto& k : loss_views) {
      ViewData v;
      v.id = static_cast<int>(k->id);
      v.image = k->image;
      v.camera = k->camera;
      v.T_world_cam = k->T_world_cam;
      a.views.push_back(v);
    }
    // Self-training (selftrain_weight): the target, and for the audit the served depth, go
    // through the window's scaling as its ground truth would.
    cv::Mat served, plane;
    const cv::Mat target =
        ac.UsesMapTargets()
            ? SelfTrainingTarget(job, loss_views,
                                 ac.audit && !ref.depth_gt.empty() ? &served : nullptr, &plane)
            : cv::Mat();
    auto as_ground_truth = [&](const cv::Mat& depth) {
      MultiViewSample t = a;
      t.depth_gt = depth;
      t.mask_gt = depth > 0;
      return t;
    };
    MultiViewSample t = target.empty() ? MultiViewSample() : as_ground_truth(target);
    MultiViewSample sv = served.empty() ? MultiViewSample() : as_ground_truth(served);
    MultiViewSample pl = plane.empty() ? MultiViewSample() : as_ground_truth(plane);
    // For the guard's audit only, never trained on (except by the measurements' oracle).
    if ((ac.audit || ac.oracle) && !ref.depth_gt.empty()) {
      a.depth_gt = ref.depth_gt;
      a.mask_gt = ref.depth_gt > 0;
    }
    if (ac.max_input_width > 0 || ac.max_input_height > 0) {
      // Scaled down (never up) apart from inference: cheaper steps, more of them.
      const NetworkSizeConfig fit{ac.max_input_width, ac.max_input_height, 32};
      a = MakeNetworkCompatible(a, fit);
      if (!target.empty()) t = MakeNetworkCompatible(t, fit);
      if (!served.empty()) sv = MakeNetworkCompatible(sv, fit);
      if (!plane.empty()) pl = MakeNetworkCompatible(pl, fit);
    }
    window.name = a.name;
    window.input = SampleToInput(a, -1, device_);
    if (!loss_views.empty()) window.input.cost_volume_views = 1 + job.adaptation_neighbours;
    const int64_t h = window.input.images.size(3) / 4, w = window.input.images.size(4) / 4;
    if (a.has_depth_gt()) {
      auto [depth, mask] = GroundTruthOnDepthGrid(a, h, w, device_);
      auto [depth_fine, mask_fine] = GroundTruthOnDepthGrid(a, 2 * h, 2 * w, device_);
      window.depth_gt = depth;
      window.mask_gt = mask > 0.5;
      window.depth_gt_fine = depth_fine;
      window.mask_gt_fine = mask_fine > 0.5;
    }
    if (!target.empty()) {
      auto [depth, mask] = GroundTruthOnDepthGrid(t, h, w, device_);
      window.depth_target = depth;
      window.mask_target = mask > 0.5;
      if (!plane.empty()) {
        window.mask_target_plane =
            (GroundTruthOnDepthGrid(pl, h, w, device_).second > 0.5) & window.mask_target;
      }
      if (!served.empty() && window.depth_gt.defined()) AuditTarget(window, sv, h, w);
    }
    adapter_->AddWindow(window);
    adapter_->Grant(config_.adaptation.steps_per_keyframe, config_.queue_policy == "block");
  }

  // The self-training target of a window: the reference's served depth where it agrees with
  // the served depth of at least selftrain_min_views of its neighbours and loss views
  // (CheckConsistency), their mean there, at the reference image's size (nearest: depth pixel
  // j on image pixel stride x j; 0 = no target). Empty when no pixel qualifies. With `served`,
  // the reference's served depth at that size too. With selftrain_plane_fill, also the planes
  // through those pixels (FillPlanes), and in `plane` the target where a plane set it (0
  // elsewhere; empty when no plane filled any pixel).
  cv::Mat SelfTrainingTarget(const Job& job,
                             const std::vector<std::shared_ptr<KeyframeEntry>>& loss_views,
                             cv::Mat* served, cv::Mat* plane) const {
    const OnlineAdapterConfig& ac = config_.adaptation;
    std::shared_ptr<const DepthView> ref;
    std::vector<std::shared_ptr<const DepthView>> others;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ref = job.reference->depth;
      for (const auto& n : job.neighbours) {
        if (n->depth) others.push_back(n->depth);
      }
      for (const auto& k : loss_views) {
        if (k->depth) others.push_back(k->depth);
      }
    }
    if (!ref || static_cast<int>(others.size()) < ac.selftrain_min_views) return {};
    ConsistencyConfig c;
    c.max_reprojection_px = config_.map.consistency.max_reprojection_px;
    c.max_relative_depth = ac.selftrain_max_relative_depth;
    c.min_consistent_views = ac.selftrain_min_views;
    c.min_confidence = ac.selftrain_min_confidence;
    c.num_threads = 1;
    std::vector<const DepthView*> ptrs;
    for (const auto& o : others) ptrs.push_back(o.get());
    const ConsistencyResult r = CheckConsistency(*ref, ptrs, c);
    if (r.kept_pixels == 0) return {};
    const cv::Size size = job.reference->image.size();
    cv::Mat target;
    cv::Mat fused = r.fused_depth;
    if (ac.selftrain_plane_fill) {
      PlaneFillConfig pc;
      pc.max_residual = ac.selftrain_plane_max_residual;
      const PlaneFillResult f = FillPlanes(r.fused_depth, pc);
      fused = f.depth;
      if (f.filled_pixels > 0) {
        cv::Mat filled_depth = cv::Mat::zeros(f.depth.size(), CV_32FC1);
        f.depth.copyTo(filled_depth, f.filled);
        cv::resize(filled_depth, *plane, size, 0, 0, cv::INTER_NEAREST);
      }
    }
    cv::resize(fused, target, size, 0, 0, cv::INTER_NEAREST);
    if (served) cv::resize(ref->depth, *served, size, 0, 0, cv::INTER_NEAREST);
    return target;
  }

  // The audit of a window's target against its ground truth (adapt-bag): AbsRel over the
  // target's pixels, of the served depth (`served`, scaled like the window) over every
  // ground-truth pixel, and of the planes' targets and the served depth over the planes' pixels.
  void AuditTarget(const TrainingExample& window, const MultiViewSample& served, int64_t h,
                   int64_t w) {
    torch::NoGradGuard no_grad;
    auto [served_depth, served_mask] = GroundTruthOnDepthGrid(served, h, w, device_);
    if (!served_depth.defined()) return;
    const torch::Tensor gt_valid = window.mask_gt & (window.depth_gt > 0);
    const torch::Tensor on_target = gt_valid & window.mask_target;
    const torch::Tensor on_served = gt_valid & (served_mask > 0.5);
    const torch::Tensor on_plane = window.mask_target_plane.defined()
                                       ? on_served & window.mask_target_plane
                                       : torch::zeros_like(on_served);
    auto abs_rel_sum = [&](const torch::Tensor& depth, const torch::Tensor& valid) {
      const torch::Tensor gt = window.depth_gt.masked_select(valid);
      return ((depth.masked_select(valid) - gt).abs() / gt).sum().item<double>();
    };
    TargetAudit audit;
    audit.target_sum = abs_rel_sum(window.depth_target, on_target);
    audit.target_pixels = on_target.sum().item<int64_t>();
    audit.served_sum = abs_rel_sum(served_depth, on_served);
    audit.served_pixels = on_served.sum().item<int64_t>();
    audit.plane_sum = abs_rel_sum(window.depth_target, on_plane);
    audit.plane_served_sum = abs_rel_sum(served_depth, on_plane);
    audit.plane_pixels = on_plane.sum().item<int64_t>();
    adapter_->AuditTarget(audit);
  }

  // Whether `frame`'s pose jumped from the previous frame's (pose_jump_max_speed /
  // _angular_speed); counts and describes it. mutex_ held.
  bool PoseJumped(const Frame& frame) {
    const KeyframeSelectorConfig& k = config_.keyframes;
    const bool had = has_last_pose_;
    const Eigen::Isometry3d last = last_pose_;
    const StampNs last_stamp = last_pose_stamp_;
    has_last_pose_ = true;
    last_pose_ = frame.T_world_cam;
    last_pose_stamp_ = frame.stamp_ns;
    if (!had || (k.pose_jump_max_speed <= 0 && k.pose_jump_max_angular_speed <= 0)) return false;
    const double dt = std::max(std::fabs(StampSeconds(frame.stamp_ns - last_stamp)), 0.01);
    const Eigen::Isometry3d d = last.inverse() * frame.T_world_cam;
    const double metres = d.translation().norm();
    const double degrees = Eigen::AngleAxisd(d.rotation()).angle() * 180.0 / M_PI;
    const bool fast = k.pose_jump_max_speed > 0 && metres > k.pose_jump_max_speed * dt;
    const bool turned =
        k.pose_jump_max_angular_speed > 0 && degrees > k.pose_jump_max_angular_speed * dt;
    if (!fast && !turned) return false;
    std::ostringstream why;
    why << std::fixed;
    why.precision(2);
    why << "pose jump at " << StampSeconds(frame.stamp_ns) << " s: " << metres << " m and "
        << degrees << " deg in " << dt << " s (pose_jump_max_speed " << k.pose_jump_max_speed
        << " m/s, pose_jump_max_angular_speed " << k.pose_jump_max_angular_speed
        << " deg/s); a relocalisation or odometry reset? Mapping goes on from the new pose"
        << (k.map_reset_on_jump ? ", the map was cleared (map_reset_on_jump)"
                                : ", unpaired with what came before");
    ++stats_.pose_jumps;
    stats_.last_pose_jump = why.str();
    return true;
  }

  struct PendingWindow {
    Job job;
    std::vector<double> hypotheses;
  };
  // Windows waiting for their loss views (adaptation_loss_views); the worker thread's only.
  std::deque<PendingWindow> pending_windows_;

  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::shared_ptr<KeyframeEntry>> keyframes_;
  std::deque<Job> queue_;
  bool stop_ = false;
  bool busy_ = false;
  double scene_depth_ = 2.0;
  // The previous frame's pose (pose jumps) and the segment the next keyframe belongs to.
  bool has_last_pose_ = false;
  Eigen::Isometry3d last_pose_ = Eigen::Isometry3d::Identity();
  StampNs last_pose_stamp_ = 0;
  int64_t segment_ = 0;
  // The map holds keyframes of this segment and later ones (map_reset_on_jump); both guarded
  // by map_reset_mutex_, taken after mutex_ when both are held.
  int64_t map_segment_ = 0;
  std::mutex map_reset_mutex_;
  int64_t weights_version_ = 0;
  PipelineStats stats_;
  std::thread worker_;
};

MappingPipeline::MappingPipeline(Config config)
    : impl_(std::make_unique<Impl>(std::move(config))) {}
MappingPipeline::~MappingPipeline() = default;

void MappingPipeline::SetOutputCallback(OutputCallback cb) { impl_->output_cb_ = std::move(cb); }
void MappingPipeline::SetWeightsCallback(WeightsCallback cb) { impl_->weights_cb_ = std::move(cb); }
void MappingPipeline::Start() { impl_->Start(); }
void MappingPipeline::Stop() { impl_->Stop(); }
void MappingPipeline::RequestStop() { impl_->RequestStop(); }
bool MappingPipeline::AddFrame(const Frame& frame) { return impl_->AddFrame(frame); }
void MappingPipeline::Flush() { impl_->Flush(); }
IncrementalMap& MappingPipeline::map() { return *impl_->map_; }
void MappingPipeline::SaveMap(const std::string& path) const { impl_->map_->SavePly(path); }
void MappingPipeline::SaveWeights(const std::string& path) const {
  impl_->adapter_->SaveWeights(path);
}
void MappingPipeline::SetAdaptationEnabled(bool enabled) { impl_->adapter_->SetEnabled(enabled); }
bool MappingPipeline::adaptation_enabled() const { return impl_->adapter_->enabled(); }
void MappingPipeline::ResetAdaptation() { impl_->adapter_->Reset(); }
void MappingPipeline::CheckAdaptationNow() { impl_->adapter_->CheckNow(); }
std::vector<GuardDecision> MappingPipeline::guard_decisions() const {
  return impl_->adapter_->guard_decisions();
}
void MappingPipeline::ClearMap() { impl_->map_->Clear(); }
PipelineStats MappingPipeline::stats() const { return impl_->Stats(); }
const MappingPipeline::Config& MappingPipeline::config() const { return impl_->config_; }
std::string MappingPipeline::device_name() const { return impl_->device_.str(); }
int MappingPipeline::input_width() const { return impl_->input_width_; }
int MappingPipeline::input_height() const { return impl_->input_height_; }

}  // namespace adaptive_mvs
