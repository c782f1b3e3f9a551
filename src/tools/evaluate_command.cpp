// `amvs evaluate`: depth maps against ground-truth depth, point clouds against a ground-truth
// cloud (DTU accuracy / completeness / F-score), a table for people and JSON for scripts.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <sstream>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/eval/depth_metrics.h"
#include "adaptive_mvs/eval/dtu_observability.h"
#include "adaptive_mvs/eval/point_cloud_metrics.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "commands.h"

namespace adaptive_mvs::tools {
namespace {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct EvaluateOptions {
  // Point clouds.
  std::string cloud, gt_cloud, dtu_mask;
  PointCloudMetricsConfig cloud_config;
  // Depth maps.
  std::string depth_dir, gt_depth_dir, mask_dir;
  DepthMetricsConfig depth_config;
  double png_scale = 0.001;
  std::string resample = "gt-to-pred";
  // Both.
  std::string json;
  size_t benchmark = 0;
};

const char* kEvaluateFooter =
    R"(Point clouds (--cloud EST.ply --gt-cloud GT.ply), as the DTU evaluation:
  accuracy      mean distance estimate -> nearest ground-truth point, over distances < --cap
  completeness  mean distance ground truth -> nearest estimated point, over distances < --cap
  overall       (accuracy + completeness) / 2
  precision / recall / F-score at each --thresholds value (fractions of all points within it)
  Units are the clouds' (metres for amvs render scans; DTU is in mm: --cap 20 --thresholds
  1,2 --thin 0.2). --thin thins both clouds to a minimum spacing first. --dtu-mask takes DTU's
  observability data converted by scripts/convert_dtu_masks.py: accuracy then only counts
  estimated points in observable voxels, completeness only ground truth above the table plane.
Depth maps (--depth-dir PRED --gt-depth-dir GT): every prediction <name>.pfm / .png is paired
  with GT/<name>.pfm or .png (16-bit PNGs in mm: x --png-scale). Metrics pool all pixels with
  valid ground truth (> 0, finite, in [--min-depth, --max-depth], non-zero in --mask-dir/<name>.png)
  and a valid prediction; coverage = their share of the valid ground truth. A prediction at a
  lower resolution than the ground truth (amvs infer: 1/4) is compared after nearest-neighbour
  resampling, by default of the ground truth to the prediction's size (--resample).
--json FILE writes every number. --benchmark N times an N x N point evaluation on generated
clouds (a sphere of radius 100 sampled twice) and exits.

Examples:
  amvs evaluate --cloud fused.ply --gt-cloud scan/gt_points.ply --cap 0.05 --thresholds 0.002,0.005
  amvs evaluate --depth-dir results/scan/depth_est --gt-depth-dir data/scan/depths --abs-thresholds 0.01,0.05
  amvs evaluate --cloud mvsnet009_l3.ply --gt-cloud stl009_total.ply --thin 0.2 --thresholds 1,2 --dtu-mask obs9.obsmask
  amvs evaluate --benchmark 1000000)";

std::string Fixed(double v, int digits) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

std::string Pct(double fraction) { return Fixed(100 * fraction, 2) + " %"; }

// A mean over no distances (nothing under --cap) is no score: null in JSON, "n/a" in text.
nlohmann::json MeanOrNull(double mean, size_t count) {
  return count > 0 ? nlohmann::json(mean) : nlohmann::json(nullptr);
}
std::string MeanOrNa(double mean, size_t count) {
  return count > 0 ? Fixed(mean, 6) : std::string("n/a (no distance under the cap)");
}

nlohmann::json CloudJson(const PointCloudMetrics& m, const PointCloudMetricsConfig& c) {
  const bool both = m.est_below_cap > 0 && m.gt_below_cap > 0;
  nlohmann::json j = {{"accuracy", MeanOrNull(m.accuracy, m.est_below_cap)},
                      {"completeness", MeanOrNull(m.completeness, m.gt_below_cap)},
                      {"overall", MeanOrNull(m.overall, both ? 1 : 0)},
                      {"accuracy_median", m.accuracy_median},
                      {"completeness_median", m.completeness_median},
                      {"cap", c.cap},
                      {"thin_spacing", c.thin_spacing},
                      {"est_points", m.est_points},
                      {"gt_points", m.gt_points},
                      {"est_used", m.est_used},
                      {"gt_used", m.gt_used},
                      {"est_below_cap", m.est_below_cap},
                      {"gt_below_cap", m.gt_below_cap},
                      {"seconds_thinning", m.seconds_thinning},
                      {"seconds_trees", m.seconds_trees},
                      {"seconds_queries", m.seconds_queries}};
  nlohmann::json t = nlohmann::json::array();
  for (size_t k = 0; k < c.thresholds.size(); ++k) {
    t.push_back({{"threshold", c.thresholds[k]},
                 {"precision", m.precision[k]},
                 {"recall", m.recall[k]},
                 {"fscore", m.fscore[k]}});
  }
  j["thresholds"] = t;
  return j;
}

void PrintCloud(const PointCloudMetrics& m, const PointCloudMetricsConfig& c, double seconds) {
  std::cout << "Point cloud metrics (cap " << c.cap
            << (c.thin_spacing > 0 ? ", thinned to " + Fixed(c.thin_spacing, 4) + " spacing"
                                   : std::string(", no thinning"))
            << ")\n"
            << "  points: estimate " << m.est_points << " (" << m.est_used << " used, "
            << m.est_below_cap << " below cap), ground truth " << m.gt_points << " (" << m.gt_used
            << " used, " << m.gt_below_cap << " below cap)\n"
            << "  " << std::left << std::setw(14) << "accuracy"
            << MeanOrNa(m.accuracy, m.est_below_cap) << "   (median " << Fixed(m.accuracy_median, 6)
            << ")\n"
            << "  " << std::setw(14) << "completeness" << MeanOrNa(m.completeness, m.gt_below_cap)
            << "   (median " << Fixed(m.completeness_median, 6) << ")\n"
            << "  " << std::setw(14) << "overall"
            << MeanOrNa(m.overall, m.est_below_cap > 0 && m.gt_below_cap > 0 ? 1 : 0) << "\n";
  if (m.est_below_cap == 0 || m.gt_below_cap == 0) {
    std::cout << "  note: no " << (m.est_below_cap == 0 ? "estimated" : "ground-truth")
              << " point lies within --cap " << c.cap
              << " of the other cloud: the clouds do not overlap (another frame or unit?) or "
                 "the cap is too small\n";
  }
  if (!c.thresholds.empty()) {
    std::cout << "  " << std::setw(12) << "threshold" << std::setw(12) << "precision"
              << std::setw(12) << "recall"
              << "F-score\n";
    for (size_t k = 0; k < c.thresholds.size(); ++k) {
      std::ostringstream t;
      t << c.thresholds[k];
      std::cout << "  " << std::setw(12) << t.str() << std::setw(12) << Pct(m.precision[k])
                << std::setw(12) << Pct(m.recall[k]) << Pct(m.fscore[k]) << "\n";
    }
  }
  std::cout << std::right << "  time: " << Fixed(seconds, 2) << " s (thinning "
            << Fixed(m.seconds_thinning, 2) << " s, k-d trees " << Fixed(m.seconds_trees, 2)
            << " s, nearest-neighbour queries " << Fixed(m.seconds_queries, 2) << " s)\n";
}

std::vector<Eigen::Vector3f> SpherePoints(size_t n, double radius, double noise, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal(0.f, 1.f);
  std::vector<Eigen::Vector3f> pts(n);
  for (auto& p : pts) {
    Eigen::Vector3f d(normal(rng), normal(rng), normal(rng));
    d.normalize();
    p = d * static_cast<float>(radius + noise * normal(rng));
  }
  return pts;
}

nlohmann::json EvaluateClouds(const EvaluateOptions& o) {
  const auto t0 = Clock::now();
  const PointCloud est = ReadPly(o.cloud);
  const PointCloud gt = ReadPly(o.gt_cloud);
  const double read_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  DtuObservability obs;
  if (!o.dtu_mask.empty()) obs = ReadDtuObservability(o.dtu_mask);
  const auto t1 = Clock::now();
  PointCloudMetricsConfig cloud_config = o.cloud_config;
  cloud_config.estimate_name = o.cloud;
  cloud_config.ground_truth_name = o.gt_cloud;
  const PointCloudMetrics m =
      EvaluatePointClouds(est.points, gt.points, cloud_config, o.dtu_mask.empty() ? nullptr : &obs);
  const double seconds = std::chrono::duration<double>(Clock::now() - t1).count();
  std::cout << "Estimate " << o.cloud << "\nGround truth " << o.gt_cloud << "\n"
            << "  read both in " << Fixed(read_seconds, 2) << " s"
            << (o.dtu_mask.empty() ? "" : ", DTU observability " + o.dtu_mask) << "\n";
  PrintCloud(m, o.cloud_config, seconds);
  nlohmann::json j = CloudJson(m, o.cloud_config);
  j["estimate"] = o.cloud;
  j["ground_truth"] = o.gt_cloud;
  j["seconds"] = seconds;
  if (!o.dtu_mask.empty()) j["dtu_mask"] = o.dtu_mask;
  return j;
}

nlohmann::json DepthJson(const DepthMetrics& m, const DepthMetricsConfig& c) {
  nlohmann::json within = nlohmann::json::array();
  for (size_t k = 0; k < c.abs_thresholds.size(); ++k) {
    within.push_back({{"threshold", c.abs_thresholds[k]}, {"fraction", m.within[k]}});
  }
  // An image with no scored pixel has no errors: null, not a perfect 0.
  auto v = [&](double x) { return m.pixels > 0 ? nlohmann::json(x) : nlohmann::json(nullptr); };
  return {{"abs_rel", v(m.abs_rel)},
          {"sq_rel", v(m.sq_rel)},
          {"rmse", v(m.rmse)},
          {"log_rmse", v(m.log_rmse)},
          {"mae", v(m.mae)},
          {"delta_1.05", v(m.delta_105)},
          {"delta_1.10", v(m.delta_110)},
          {"delta_1.25", v(m.delta_125)},
          {"within", within},
          {"pixels", m.pixels},
          {"gt_pixels", m.gt_pixels},
          {"coverage", m.coverage}};
}

std::string FindWithStem(const fs::path& dir, const std::string& stem,
                         std::initializer_list<const char*> exts) {
  for (const char* e : exts) {
    const fs::path p = dir / (stem + e);
    if (fs::is_regular_file(p)) return p.string();
  }
  return "";
}

void ValidateDepthOptions(const EvaluateOptions& o) {
  if (!fs::is_directory(o.depth_dir)) {
    throw InputError(o.depth_dir, "prediction folder does not exist (--depth-dir)");
  }
  if (!fs::is_directory(o.gt_depth_dir)) {
    throw InputError(o.gt_depth_dir, "ground-truth folder does not exist (--gt-depth-dir)");
  }
  if (!o.mask_dir.empty() && !fs::is_directory(o.mask_dir)) {
    throw InputError(o.mask_dir, "mask folder does not exist (--mask-dir)");
  }
  if (o.resample != "gt-to-pred" && o.resample != "pred-to-gt") {
    throw InputError("--resample", "use gt-to-pred or pred-to-gt, got '" + o.resample + "'");
  }
  if (!(o.png_scale > 0)) throw InputError("--png-scale", "must be > 0");
}

// The .pfm / .png files of --depth-dir, sorted.
std::vector<fs::path> ListPredictions(const std::string& depth_dir) {
  std::vector<fs::path> preds;
  for (const auto& e : fs::directory_iterator(depth_dir)) {
    const std::string ext = e.path().extension().string();
    if (e.is_regular_file() && (ext == ".pfm" || ext == ".png")) preds.push_back(e.path());
  }
  std::sort(preds.begin(), preds.end());
  return preds;
}

// --mask-dir/<stem>.png for the prediction `pred_path`, at the size of its ground truth.
cv::Mat ReadMask(const EvaluateOptions& o, const std::string& stem, const fs::path& pred_path,
                 const std::string& gt_path, const cv::Mat& gt) {
  const std::string mask_path = FindWithStem(o.mask_dir, stem, {".png"});
  if (mask_path.empty()) {
    throw InputError((fs::path(o.mask_dir) / (stem + ".png")).string(),
                     "mask missing for prediction " + pred_path.string());
  }
  cv::Mat mask = cv::imread(mask_path, cv::IMREAD_GRAYSCALE);
  if (mask.empty()) throw InputError(mask_path, "cannot read mask PNG");
  if (mask.size() != gt.size()) {
    throw InputError(mask_path, "mask is " + std::to_string(mask.cols) + "x" +
                                    std::to_string(mask.rows) + ", ground truth " + gt_path + " " +
                                    std::to_string(gt.cols) + "x" + std::to_string(gt.rows));
  }
  return mask;
}

// A prediction with its ground truth and mask (empty: none), at one size.
struct DepthPair {
  cv::Mat pred, gt, mask;
  std::string resample_note;  // how the sizes were matched; empty when they were the same
};

// Reads the prediction, its ground truth and mask; a smaller prediction is matched by
// nearest-neighbour resampling as --resample says.
DepthPair ReadDepthPair(const EvaluateOptions& o, const fs::path& p, const std::string& gt_path) {
  DepthPair d;
  d.pred = ReadDepthFile(p.string(), o.png_scale);
  d.gt = ReadDepthFile(gt_path, o.png_scale);
  if (!o.mask_dir.empty()) d.mask = ReadMask(o, p.stem().string(), p, gt_path, d.gt);
  if (d.pred.size() == d.gt.size()) return d;
  if (d.pred.cols > d.gt.cols || d.pred.rows > d.gt.rows) {
    throw InputError(p.string(), "prediction " + std::to_string(d.pred.cols) + "x" +
                                     std::to_string(d.pred.rows) +
                                     " is larger than its ground truth " + gt_path + " " +
                                     std::to_string(d.gt.cols) + "x" + std::to_string(d.gt.rows));
  }
  std::ostringstream note;
  note << "prediction " << d.pred.cols << "x" << d.pred.rows << " vs ground truth " << d.gt.cols
       << "x" << d.gt.rows << ": ";
  if (o.resample == "gt-to-pred") {
    d.gt = ResampleDepthNearest(d.gt, d.pred.size());
    if (!d.mask.empty()) d.mask = ResampleDepthNearest(d.mask, d.pred.size());
    note << "ground truth (and mask) resampled to the prediction's size, nearest neighbour";
  } else {
    d.pred = ResampleDepthNearest(d.pred, d.gt.size());
    note << "prediction resampled to the ground truth's size, nearest neighbour";
  }
  d.resample_note = note.str();
  return d;
}

// The pooled metrics as a table: a header line and a line of values.
void PrintDepthTable(const DepthMetrics& m, const DepthMetricsConfig& c) {
  std::cout << "  " << std::left << std::setw(10) << "AbsRel" << std::setw(10) << "SqRel"
            << std::setw(10) << "RMSE" << std::setw(10) << "logRMSE" << std::setw(10) << "MAE"
            << std::setw(10) << "d<1.05" << std::setw(10) << "d<1.10" << std::setw(10) << "d<1.25";
  for (double t : c.abs_thresholds) {
    std::ostringstream s;
    s << "|e|<" << t;
    std::cout << std::setw(11) << s.str();
  }
  std::cout << "\n  " << std::setw(10) << Fixed(m.abs_rel, 4) << std::setw(10) << Fixed(m.sq_rel, 4)
            << std::setw(10) << Fixed(m.rmse, 4) << std::setw(10) << Fixed(m.log_rmse, 4)
            << std::setw(10) << Fixed(m.mae, 4) << std::setw(10) << Pct(m.delta_105)
            << std::setw(10) << Pct(m.delta_110) << std::setw(10) << Pct(m.delta_125);
  for (double w : m.within) std::cout << std::setw(11) << Pct(w);
  std::cout << std::right << "\n";
}

nlohmann::json EvaluateDepths(const EvaluateOptions& o) {
  ValidateDepthOptions(o);
  DepthMetricsAccumulator total(o.depth_config);
  nlohmann::json per_image = nlohmann::json::array();
  std::vector<std::string> unmatched;
  int resampled = 0;
  std::string resample_note;
  for (const fs::path& p : ListPredictions(o.depth_dir)) {
    const std::string stem = p.stem().string();
    const std::string gt_path = FindWithStem(o.gt_depth_dir, stem, {".pfm", ".png"});
    if (gt_path.empty()) {
      unmatched.push_back(p.filename().string());
      continue;
    }
    const DepthPair d = ReadDepthPair(o, p, gt_path);
    if (!d.resample_note.empty()) {
      resample_note = d.resample_note;
      ++resampled;
    }
    DepthMetricsAccumulator one(o.depth_config);
    one.Add(d.pred, d.gt, d.mask, p.string());
    total.Add(d.pred, d.gt, d.mask, p.string());
    nlohmann::json j = DepthJson(one.Result(), o.depth_config);
    j["name"] = stem;
    per_image.push_back(j);
  }
  if (per_image.empty()) {
    throw InputError(o.depth_dir,
                     "no prediction (.pfm / .png) has a ground truth of the same "
                     "name in " +
                         o.gt_depth_dir);
  }
  const DepthMetrics m = total.Result();
  if (m.pixels == 0) {
    throw InputError(o.depth_dir,
                     "no pixel has both a valid prediction and valid ground truth (" +
                         std::to_string(m.gt_pixels) + " valid ground-truth pixels in " +
                         std::to_string(per_image.size()) +
                         " image(s)): nothing to score; check that the predictions are not "
                         "all 0 or NaN, and the --png-scale and masks");
  }
  std::cout << "Depth metrics: " << per_image.size() << " image(s) of " << o.depth_dir
            << " against " << o.gt_depth_dir << " (pooled over " << m.pixels << " pixels)\n";
  if (!unmatched.empty()) {
    std::cout << "  note: " << unmatched.size() << " prediction(s) without ground truth skipped, "
              << "e.g. " << unmatched.front() << "\n";
  }
  if (resampled > 0) std::cout << "  note: " << resampled << " image(s), " << resample_note << "\n";
  std::cout << "  coverage " << Pct(m.coverage) << " of " << m.gt_pixels
            << " valid ground-truth pixels\n";
  PrintDepthTable(m, o.depth_config);
  nlohmann::json j = DepthJson(m, o.depth_config);
  j["images"] = per_image;
  j["prediction_dir"] = o.depth_dir;
  j["ground_truth_dir"] = o.gt_depth_dir;
  if (resampled > 0) j["resampling"] = resample_note;
  return j;
}

void RunEvaluate(const EvaluateOptions& o) {
  o.cloud_config.Validate();
  o.depth_config.Validate();
  nlohmann::json out;
  if (o.benchmark > 0) {
    if (o.benchmark > 100'000'000) throw InputError("--benchmark", "at most 100000000 points");
    std::cout << "Benchmark: " << o.benchmark << " x " << o.benchmark
              << " points (sphere of radius 100, noise 0.5, threads "
              << (o.cloud_config.num_threads > 0 ? std::to_string(o.cloud_config.num_threads)
                                                 : std::string("all cores"))
              << ")\n";
    const auto gt = SpherePoints(o.benchmark, 100, 0, 1);
    const auto est = SpherePoints(o.benchmark, 100, 0.5, 2);
    const auto t0 = Clock::now();
    const PointCloudMetrics m = EvaluatePointClouds(est, gt, o.cloud_config);
    const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    PrintCloud(m, o.cloud_config, seconds);
    out["benchmark"] = CloudJson(m, o.cloud_config);
    out["benchmark"]["seconds"] = seconds;
    out["benchmark"]["points"] = o.benchmark;
  } else {
    const bool clouds = !o.cloud.empty() || !o.gt_cloud.empty();
    const bool depths = !o.depth_dir.empty() || !o.gt_depth_dir.empty();
    if (!clouds && !depths) {
      throw InputError("amvs evaluate",
                       "nothing to evaluate: give --cloud and --gt-cloud, "
                       "and/or --depth-dir and --gt-depth-dir (see --help)");
    }
    if (clouds && (o.cloud.empty() || o.gt_cloud.empty())) {
      throw InputError(o.cloud.empty() ? "--cloud" : "--gt-cloud",
                       "point-cloud evaluation needs both --cloud and --gt-cloud");
    }
    if (depths && (o.depth_dir.empty() || o.gt_depth_dir.empty())) {
      throw InputError(o.depth_dir.empty() ? "--depth-dir" : "--gt-depth-dir",
                       "depth evaluation needs both --depth-dir and --gt-depth-dir");
    }
    if (clouds) out["cloud"] = EvaluateClouds(o);
    if (depths) out["depth"] = EvaluateDepths(o);
  }
  if (!o.json.empty()) {
    WriteFileAtomically(
        o.json, [&](std::ostream& s) { s << out.dump(2) << "\n"; }, false);
    std::cout << "wrote " << o.json << "\n";
  }
}

void AddEvaluateCommand(CLI::App& parent) {
  auto o = std::make_shared<EvaluateOptions>();
  CLI::App* cmd = parent.add_subcommand(
      "evaluate", "Depth maps vs ground-truth depth; point clouds vs a ground-truth cloud (DTU)");
  cmd->footer(kEvaluateFooter);
  cmd->add_option("--cloud", o->cloud, "Estimated point cloud (.ply)");
  cmd->add_option("--gt-cloud", o->gt_cloud, "Ground-truth point cloud (.ply)");
  cmd->add_option("--cap", o->cloud_config.cap, "Distances >= cap are left out of the means")
      ->capture_default_str();
  cmd->add_option("--thresholds", o->cloud_config.thresholds,
                  "Precision / recall / F-score thresholds (data units), e.g. 1,2")
      ->delimiter(',');
  cmd->add_option("--thin", o->cloud_config.thin_spacing,
                  "Thin both clouds to this minimum spacing first (DTU: 0.2)")
      ->capture_default_str();
  cmd->add_option("--dtu-mask", o->dtu_mask,
                  "DTU observability (.obsmask from scripts/convert_dtu_masks.py)");
  cmd->add_option("--depth-dir", o->depth_dir, "Folder of predicted depth maps (.pfm / .png)");
  cmd->add_option("--gt-depth-dir", o->gt_depth_dir, "Folder of ground-truth depth maps");
  cmd->add_option("--mask-dir", o->mask_dir, "Folder of valid masks <name>.png (non-zero = valid)");
  cmd->add_option("--abs-thresholds", o->depth_config.abs_thresholds,
                  "Absolute depth error thresholds for '% within' (data units), e.g. 0.01,0.05")
      ->delimiter(',');
  cmd->add_option("--min-depth", o->depth_config.min_depth, "Ignore ground truth below this")
      ->capture_default_str();
  cmd->add_option("--max-depth", o->depth_config.max_depth,
                  "Ignore ground truth above this (0 = no limit)")
      ->capture_default_str();
  cmd->add_option("--png-scale", o->png_scale, "Units per 16-bit PNG step (0.001: mm -> m)")
      ->capture_default_str();
  cmd->add_option("--resample", o->resample,
                  "gt-to-pred or pred-to-gt: which one is resampled (nearest) when sizes differ")
      ->capture_default_str();
  cmd->add_option("--json", o->json, "Write all numbers as JSON here");
  cmd->add_option("--threads", o->cloud_config.num_threads, "Threads (0 = all cores)")
      ->capture_default_str();
  cmd->add_option("--benchmark", o->benchmark,
                  "Time an N x N point-cloud evaluation on generated clouds and exit");
  cmd->callback([o]() { RunEvaluate(*o); });
}

const CommandRegistration kRegistration(50, AddEvaluateCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
