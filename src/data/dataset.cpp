#include "adaptive_mvs/data/dataset.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/colmap_dataset.h"
#include "adaptive_mvs/data/middlebury_dataset.h"
#include "adaptive_mvs/data/mvsnet_dataset.h"
#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/data/rgbd_sequence_dataset.h"
#include "adaptive_mvs/data/tum_rgbd_dataset.h"

namespace adaptive_mvs {
namespace fs = std::filesystem;

void DatasetConfig::Validate() const {
  auto fail = [](const std::string& what) { throw InputError("dataset config", what); };
  if (num_sources < 1) fail("num_sources must be at least 1");
  if (num_depths != 0 && num_depths < 2) fail("num_depths must be 0 (automatic) or at least 2");
  if (num_depths > kMaxDepthNum) {
    fail("num_depths " + std::to_string(num_depths) + " is more than " +
         std::to_string(kMaxDepthNum) + ": no cost volume of that depth fits in memory");
  }
  if (!(interval_scale > 0) || !std::isfinite(interval_scale)) {
    fail("interval_scale must be positive");
  }
  if (depth_min < 0 || depth_max < 0 || (depth_max > 0 && depth_max <= depth_min)) {
    fail("depth range must satisfy 0 < depth_min < depth_max (or both 0 for automatic)");
  }
  if ((depth_min > 0) != (depth_max > 0)) fail("set both depth_min and depth_max, or neither");
  if (!(depth_percentile_low >= 0 && depth_percentile_low < depth_percentile_high &&
        depth_percentile_high <= 1)) {
    fail("depth percentiles must satisfy 0 <= low < high <= 1");
  }
  if (!(depth_margin >= 0 && depth_margin < 1)) fail("depth_margin must be in [0, 1)");
  if (rgbd.frame_stride < 1 || rgbd.reference_stride < 1) {
    fail("rgbd frame_stride and reference_stride must be at least 1");
  }
  if (rgbd.min_frame_gap < 1 || rgbd.max_frame_gap < rgbd.min_frame_gap) {
    fail("rgbd frame gaps must satisfy 1 <= min_frame_gap <= max_frame_gap");
  }
  if (!(rgbd.depth_units_per_metre > 0)) fail("rgbd depth_units_per_metre must be positive");
  if ((rgbd.color_fx > 0) != (rgbd.color_fy != 0) || rgbd.color_fx < 0) {
    fail("rgbd colour intrinsics need both fx and fy (and cx, cy)");
  }
  if (!(tum.max_depth_gap > 0) || !(tum.max_pose_gap > 0) || !std::isfinite(tum.max_depth_gap) ||
      !std::isfinite(tum.max_pose_gap)) {
    fail("tum max_depth_gap and max_pose_gap must be positive (seconds)");
  }
  if (!(tum.depth_units_per_metre > 0)) fail("tum depth_units_per_metre must be positive");
  static const char* kCameras[] = {"", "fr1", "fr2", "fr3", "ros-default", "icl-nuim"};
  if (std::find(std::begin(kCameras), std::end(kCameras), tum.camera) == std::end(kCameras)) {
    fail("tum camera '" + tum.camera + "' is unknown; known: fr1, fr2, fr3, ros-default, icl-nuim");
  }
  if (!(rgbd.min_parallax_deg >= 0 && rgbd.min_parallax_deg < 90) ||
      !(rgbd.max_parallax_deg >= 0 && rgbd.max_parallax_deg < 180) ||
      (rgbd.max_parallax_deg > 0 && rgbd.max_parallax_deg <= rgbd.min_parallax_deg)) {
    fail(
        "rgbd parallax window must satisfy 0 <= min_parallax < max_parallax < 180 degrees "
        "(max 0 = no upper limit)");
  }
  if (!(rgbd.depth_edge_threshold >= 0 && rgbd.depth_edge_threshold < 10)) {
    fail("rgbd depth_edge_threshold must be in [0, 10) (a fraction of the depth; 0 = off)");
  }
  if (!(sample_weight > 0 && sample_weight <= 1e6)) {
    fail("sample weight must be in (0, 1e6]");
  }
  if (!(tum.quaternion_tolerance > 0 && tum.quaternion_tolerance < 1)) {
    fail("tum quaternion_tolerance must be in (0, 1)");
  }
  if (middlebury.has_bounding_box &&
      !(middlebury.bbox_min.array() < middlebury.bbox_max.array()).all()) {
    fail("middlebury bounding box: every coordinate of the min corner must be below the max's");
  }
  if (!(middlebury.convergence_relative_range > 0 && middlebury.convergence_relative_range < 1)) {
    fail("middlebury convergence_relative_range must be in (0, 1)");
  }
  if (mvsnet.lights.empty()) fail("mvsnet lights must not be empty");
  for (int l : mvsnet.lights) {
    if (l < 0 || l > 6) fail("DTU lights are 0..6, got " + std::to_string(l));
  }
  if (!(mvsnet.dtu_train_k_scale > 0)) fail("dtu_train_k_scale must be positive");
}

void MultiViewDataset::CheckIndex(size_t i) const {
  if (i >= size()) {
    throw std::out_of_range("sample " + std::to_string(i) + " requested from a dataset of " +
                            std::to_string(size()));
  }
}

std::vector<int> MultiViewDataset::PickViewsOrSkip(const std::vector<double>& scores, int reference,
                                                   int num_sources, const std::string& label,
                                                   const std::string& found,
                                                   const std::string& hint) {
  const auto top = SelectTopViews(scores, num_sources, reference);
  if (static_cast<int>(top.size()) < num_sources) {
    Skip(label + ": only " + std::to_string(top.size()) + " " + found + ", need " +
         std::to_string(num_sources) + hint);
    return {};
  }
  std::vector<int> views = {reference};
  for (const auto& [index, score] : top) views.push_back(index);
  return views;
}

void MultiViewDataset::RequireSamples(size_t samples, const std::string& path,
                                      const std::string& what) const {
  if (samples > 0) return;
  // The first line is often a note of the indexing (files left out); the last is about a
  // reference itself: both, when they differ.
  std::string problems = skipped_.empty() ? "none" : skipped_.front();
  if (skipped_.size() > 1) problems += "; last: " + skipped_.back();
  throw InputError(path, "no usable " + what + " (" + std::to_string(skipped_.size()) +
                             " skipped). First problem: " + problems);
}

ViewData LoadView(int id, const std::string& image_path, const Eigen::Isometry3d& T_world_cam,
                  const std::function<PinholeCamera(int width, int height)>& camera_for) {
  ViewData view;
  view.id = id;
  view.image_path = image_path;
  view.image = ReadRgbImage(image_path);
  view.camera = camera_for(view.image.cols, view.image.rows);
  view.T_world_cam = T_world_cam;
  return view;
}

void SetSampleDepths(const DatasetConfig& config, double depth_min, double depth_max,
                     MultiViewSample* sample) {
  sample->depth_hypotheses = ConfiguredDepthHypotheses(config, depth_min, depth_max);
  sample->depth_min = sample->depth_hypotheses.front();
  sample->depth_max = sample->depth_hypotheses.back();
}

std::vector<std::string> SortedSubdirectories(const std::string& dir) {
  std::vector<std::string> dirs;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code ec_dir;
    if (fs::is_directory(it->path(), ec_dir)) dirs.push_back(it->path().string());
  }
  std::sort(dirs.begin(), dirs.end());
  return dirs;
}

std::vector<std::string> DatasetFormats() {
  return {"dtu-train", "dtu-test", "blendedmvs", "rgbd", "tum", "middlebury", "colmap"};
}

namespace {

bool IsDir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}
bool IsFile(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

bool HasFileMatching(const fs::path& dir, const std::string& suffix,
                     const std::string& prefix = "") {
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() >= suffix.size() + prefix.size() &&
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0 &&
        name.compare(0, prefix.size(), prefix) == 0) {
      return true;
    }
  }
  return false;
}

const char* kFormatNeeds =
    "  dtu-train:  Cameras/pair.txt, Cameras/train/*_cam.txt, Rectified/scan*_train/\n"
    "  dtu-test:   <scene>/cams/, <scene>/images/, <scene>/pair.txt (or the scene folder "
    "itself)\n"
    "  blendedmvs: <PID>/blended_images/, <PID>/cams/pair.txt (or the PID folder itself)\n"
    "  rgbd:       camera-intrinsics.txt and frame-NNNNNN.{color.jpg|color.png,depth.png,"
    "pose.txt}\n"
    "  tum:        rgb.txt and depth.txt (or associated.txt / associations.txt), groundtruth.txt "
    "(or *.gt.freiburg), rgb/, depth/ (TUM "
    "RGB-D)\n"
    "  middlebury: a *_par.txt file (the folder holding it, or the file)\n"
    "  colmap:     cameras.txt, images.txt, points3D.txt (the model folder, or a workspace with "
    "sparse/ or sparse/0/)";

}  // namespace

FormatDetection DetectDatasetFormat(const std::string& path) {
  const fs::path p(path);
  if (!fs::exists(p)) return {"", "dataset path does not exist"};
  if (IsFile(p)) {
    const std::string name = p.filename().string();
    if (name.size() > 8 && name.substr(name.size() - 8) == "_par.txt") {
      return {"middlebury", "a Middlebury *_par.txt file"};
    }
    if (name == "cameras.txt" || name == "images.txt" || name == "points3D.txt") {
      return {"colmap", "a file of a COLMAP text model"};
    }
    return {"", "is a file but neither a Middlebury *_par.txt nor a COLMAP model file"};
  }
  if (IsFile(p / "Cameras" / "pair.txt") && IsDir(p / "Rectified")) {
    return {"dtu-train", "Cameras/pair.txt and Rectified/ (the MVSNet DTU training layout)"};
  }
  if (MvsnetDataset::IsBlendedMvsScene(p.string())) {
    return {"blendedmvs", "blended_images/ and cams/pair.txt (one BlendedMVS scene)"};
  }
  if (MvsnetDataset::IsDtuTestScene(p.string())) {
    return {"dtu-test", "cams/, images/ and pair.txt (one MVSNet-format scene)"};
  }
  int blended = 0, dtu = 0;
  for (const fs::path d : SortedSubdirectories(p.string())) {
    if (MvsnetDataset::IsBlendedMvsScene(d.string())) ++blended;
    if (MvsnetDataset::IsDtuTestScene(d.string())) ++dtu;
  }
  if (blended > 0 && blended >= dtu) {
    return {"blendedmvs", std::to_string(blended) +
                              " subfolder(s) with blended_images/ and cams/pair.txt (BlendedMVS)"};
  }
  if (dtu > 0) {
    return {"dtu-test", std::to_string(dtu) +
                            " subfolder(s) with cams/, images/ and pair.txt (MVSNet scan layout)"};
  }
  const bool tum_lists = IsFile(p / "rgb.txt") && IsFile(p / "depth.txt");
  const bool icl = IsFile(p / "associations.txt") && IsDir(p / "rgb") && IsDir(p / "depth");
  if (tum_lists || IsFile(p / "associated.txt") || icl) {
    return {"tum", std::string(tum_lists ? "rgb.txt and depth.txt"
                               : icl     ? "associations.txt, rgb/ and depth/ (ICL-NUIM)"
                                         : "associated.txt") +
                       " (TUM RGB-D sequence)"};
  }
  if (IsFile(p / "camera-intrinsics.txt") || HasFileMatching(p, ".pose.txt", "frame-")) {
    return {"rgbd", "camera-intrinsics.txt / frame-*.pose.txt (RGB-D sequence, 7-Scenes layout)"};
  }
  if (HasFileMatching(p, "_par.txt")) return {"middlebury", "a *_par.txt file (Middlebury)"};
  for (const fs::path& m : {p, p / "sparse", p / "sparse" / "0"}) {
    if (IsFile(m / "cameras.txt") || IsFile(m / "cameras.bin")) {
      return {"colmap", "a COLMAP model in " + m.string()};
    }
  }
  return {"", std::string("no known dataset layout in this folder. Each format needs:\n") +
                  kFormatNeeds};
}

std::unique_ptr<MultiViewDataset> OpenDataset(const std::string& format, const std::string& path,
                                              const DatasetConfig& config) {
  config.Validate();
  std::string f = format;
  std::string detection;
  if (f == "auto") {
    const FormatDetection d = DetectDatasetFormat(path);
    if (d.format.empty()) throw InputError(path, d.reason);
    f = d.format;
    detection = "detected " + d.format + ": " + d.reason;
  } else if (!fs::exists(path)) {
    throw InputError(path, "dataset path does not exist");
  }
  std::unique_ptr<MultiViewDataset> dataset;
  if (f == "dtu-train") {
    dataset = std::make_unique<MvsnetDataset>(MvsnetLayout::kDtuTrain, path, config);
  } else if (f == "dtu-test" || f == "mvsnet") {
    dataset = std::make_unique<MvsnetDataset>(MvsnetLayout::kDtuTest, path, config);
  } else if (f == "blendedmvs") {
    dataset = std::make_unique<MvsnetDataset>(MvsnetLayout::kBlendedMvs, path, config);
  } else if (f == "rgbd") {
    dataset = std::make_unique<RgbdSequenceDataset>(path, config);
  } else if (f == "tum") {
    dataset = std::make_unique<TumRgbdDataset>(path, config);
  } else if (f == "middlebury") {
    dataset = std::make_unique<MiddleburyDataset>(path, config);
  } else if (f == "colmap") {
    dataset = std::make_unique<ColmapDataset>(path, config);
  } else {
    std::string names;
    for (const auto& n : DatasetFormats()) names += n + ", ";
    throw InputError("", "unknown dataset format '" + format + "' (use " + names + "or auto)");
  }
  dataset->set_detection(detection);
  return dataset;
}

namespace {

// OpenCV decodes what it can of a truncated JPEG and only warns: a JPEG must end with its
// end-of-image marker (FF D9; a few padding bytes after it are allowed).
void CheckJpegComplete(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (ext != ".jpg" && ext != ".jpeg") return;
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  const std::streamoff size = in.tellg();
  const std::streamoff tail = std::min<std::streamoff>(size, 64);
  std::string bytes(static_cast<size_t>(tail), '\0');
  in.seekg(size - tail);
  in.read(&bytes[0], tail);
  if (bytes.find("\xFF\xD9") == std::string::npos) {
    throw InputError(path,
                     "truncated JPEG: it has no end-of-image marker (an interrupted copy "
                     "or download?); copy the file again");
  }
}

}  // namespace

cv::Mat ReadRgbImage(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw InputError(path, "image file is missing");
  if (fs::file_size(path, ec) == 0) throw InputError(path, "image file is empty (0 bytes)");
  CheckJpegComplete(path);
  cv::Mat raw;
  try {
    raw = cv::imread(path, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
  } catch (const cv::Exception& e) {  // e.g. a header claiming 100000 x 100000 pixels
    throw InputError(path, "cannot decode image: " + e.err +
                               " (a corrupt header, or more pixels than OpenCV reads: "
                               "CV_IO_MAX_IMAGE_PIXELS raises that limit)");
  }
  if (raw.empty()) throw InputError(path, "cannot decode image (corrupt or unsupported format)");
  cv::Mat rgb;
  switch (raw.channels()) {
    case 1:
      cv::cvtColor(raw, rgb, cv::COLOR_GRAY2RGB);
      break;
    case 3:
      cv::cvtColor(raw, rgb, cv::COLOR_BGR2RGB);
      break;
    case 4:
      cv::cvtColor(raw, rgb, cv::COLOR_BGRA2RGB);
      break;
    default:
      throw InputError(path, "image has " + std::to_string(raw.channels()) + " channels");
  }
  double scale = 1.0 / 255.0;
  if (raw.depth() == CV_16U) {
    scale = 1.0 / 65535.0;
  } else if (raw.depth() == CV_32F) {
    scale = 1.0;
  } else if (raw.depth() != CV_8U) {
    throw InputError(path, "unsupported image bit depth (use 8 or 16 bits per channel)");
  }
  cv::Mat out;
  rgb.convertTo(out, CV_32FC3, scale);
  return out;
}

cv::Mat MakeDepthMask(cv::Mat& depth) {
  CV_Assert(depth.type() == CV_32FC1);
  cv::Mat mask(depth.size(), CV_8UC1);
  for (int r = 0; r < depth.rows; ++r) {
    float* d = depth.ptr<float>(r);
    uint8_t* m = mask.ptr<uint8_t>(r);
    for (int c = 0; c < depth.cols; ++c) {
      const bool valid = std::isfinite(d[c]) && d[c] > 0;
      if (!valid) d[c] = 0;
      m[c] = valid ? 255 : 0;
    }
  }
  return mask;
}

bool RobustDepthRange(std::vector<double> v, double p_low, double p_high, double margin,
                      double* depth_min, double* depth_max, int min_count) {
  v.erase(
      std::remove_if(v.begin(), v.end(), [](double d) { return !(d > 0) || !std::isfinite(d); }),
      v.end());
  if (v.empty() || static_cast<int>(v.size()) < min_count) return false;
  auto at = [&](double p) {
    const size_t k =
        std::min(v.size() - 1, static_cast<size_t>(std::floor(p * (v.size() - 1) + 0.5)));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return v[k];
  };
  const double lo = at(p_low), hi = at(p_high);
  *depth_min = lo * (1 - margin);
  *depth_max = hi * (1 + margin);
  if (!(*depth_max > *depth_min)) *depth_max = *depth_min * (1 + 2 * margin) + 1e-6;
  return true;
}

bool RobustDepthRange(const cv::Mat& depth, double p_low, double p_high, double margin,
                      double* depth_min, double* depth_max, int min_count) {
  CV_Assert(depth.type() == CV_32FC1);
  std::vector<double> v;
  v.reserve(depth.total());
  for (int r = 0; r < depth.rows; ++r) {
    const float* d = depth.ptr<float>(r);
    for (int c = 0; c < depth.cols; ++c) {
      if (d[c] > 0 && std::isfinite(d[c])) v.push_back(d[c]);
    }
  }
  return RobustDepthRange(std::move(v), p_low, p_high, margin, depth_min, depth_max, min_count);
}

std::vector<double> ConfiguredDepthHypotheses(const DatasetConfig& config, double depth_min,
                                              double depth_max) {
  const int d = config.num_depths > 0 ? config.num_depths : DatasetConfig::kDefaultNumDepths;
  return SampleDepthHypotheses(depth_min, depth_max, d, config.depth_sampling);
}

double ParseNumberToken(const std::string& source, const std::string& token,
                        const std::string& what) {
  try {
    size_t pos = 0;
    const double v = std::stod(token, &pos);
    if (pos != token.size() || !std::isfinite(v)) throw std::invalid_argument(token);
    return v;
  } catch (const std::exception&) {
    throw InputError(source, "expected a number for " + what + ", found '" + token + "'");
  }
}

bool SceneSelected(const DatasetConfig& config, const std::string& scene) {
  return config.scenes.empty() ||
         std::find(config.scenes.begin(), config.scenes.end(), scene) != config.scenes.end();
}

}  // namespace adaptive_mvs
