#include "adaptive_mvs/data/middlebury_dataset.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/geometry/view_selection.h"

namespace adaptive_mvs {
namespace fs = std::filesystem;
namespace {

// Sources closer than this fraction of the scene depth (a triangulation angle of ~0.3 degrees)
// add no parallax; PoseScore still rates a view rotated about the same centre slightly positive.
constexpr double kMinBaselineFraction = 0.005;

constexpr size_t kParFields = 1 + 9 + 9 + 3;

std::string ImageProblem(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return "image " + path + " is missing";
  if (fs::file_size(path, ec) == 0) return "image " + path + " is empty (0 bytes)";
  return "";
}

// `path` itself, or the one *_par.txt camera file in the folder `path`.
std::string FindParFile(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    std::vector<fs::path> pars;
    for (fs::directory_iterator it(path, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string n = it->path().filename().string();
      if (n.size() > 8 && n.substr(n.size() - 8) == "_par.txt") pars.push_back(it->path());
    }
    if (pars.empty()) {
      throw InputError(path,
                       "no *_par.txt camera file in this folder (point at the folder of a "
                       "Middlebury set or at its *_par.txt)");
    }
    if (pars.size() > 1) {
      std::sort(pars.begin(), pars.end());
      throw InputError(path, "several *_par.txt files (" + pars[0].filename().string() + ", " +
                                 pars[1].filename().string() + ", ...): point at one of them");
    }
    return pars[0].string();
  }
  if (fs::is_regular_file(path, ec)) return path;
  throw InputError(path, "Middlebury camera file or folder does not exist");
}

// The point closest (least squares) to the optical axes of the views, when they converge.
bool ConvergencePoint(const std::vector<MiddleburyView>& views, Eigen::Vector3d* point) {
  // Least-squares point nearest to all optical axes: sum_i (I - d d^T)(p - c_i) = 0.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto& v : views) {
    const Eigen::Vector3d d = OpticalAxis(v.T_world_cam);
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * CameraCenter(v.T_world_cam);
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(A);
  const bool converges = eig.eigenvalues()(0) > 1e-3 * eig.eigenvalues()(2);
  if (converges) *point = A.ldlt().solve(b);
  return converges;
}

// z of the world point in the view's camera frame.
double DepthIn(const MiddleburyView& v, const Eigen::Vector3d& p_world) {
  return (v.T_world_cam.inverse() * p_world).z();
}

}  // namespace

std::vector<MiddleburyView> ReadMiddleburyParFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open Middlebury camera file (missing or unreadable)");
  std::vector<std::pair<int, std::string>> lines;  // (line number, text)
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.find_first_not_of(" \t\r\v\f") != std::string::npos) lines.emplace_back(n, line);
  }
  if (lines.empty()) throw InputError(path, "Middlebury camera file is empty");
  std::istringstream first(lines[0].second);
  std::string count_token, extra;
  first >> count_token >> extra;
  const double count_d = ParseNumberToken(
      path, count_token, "the number of images on line " + std::to_string(lines[0].first));
  if (!extra.empty() || count_d < 1 || count_d > 1e9 || count_d != std::floor(count_d)) {
    throw InputError(path, "line " + std::to_string(lines[0].first) +
                               ": expected the number of images (a positive whole number) "
                               "alone on the first line");
  }
  const size_t count = static_cast<size_t>(count_d);
  if (lines.size() - 1 < count) {
    throw InputError(path, "truncated: announces " + std::to_string(count) +
                               " images but has only " + std::to_string(lines.size() - 1) +
                               " camera lines");
  }
  if (lines.size() - 1 > count) {
    throw InputError(path, "announces " + std::to_string(count) + " images but has " +
                               std::to_string(lines.size() - 1) + " camera lines");
  }
  static const char* kNames[] = {"k11", "k12", "k13", "k21", "k22", "k23", "k31",
                                 "k32", "k33", "r11", "r12", "r13", "r21", "r22",
                                 "r23", "r31", "r32", "r33", "t1",  "t2",  "t3"};
  std::vector<MiddleburyView> views;
  for (size_t i = 1; i < lines.size(); ++i) {
    const std::string where = "line " + std::to_string(lines[i].first);
    std::istringstream s(lines[i].second);
    std::vector<std::string> tok;
    std::string t;
    while (s >> t) tok.push_back(t);
    if (tok.size() != kParFields) {
      throw InputError(path, where + ": expected " + std::to_string(kParFields) +
                                 " fields (name, 9 of K, 9 of R, 3 of t), found " +
                                 std::to_string(tok.size()));
    }
    double v[21];
    for (int k = 0; k < 21; ++k) {
      v[k] = ParseNumberToken(path, tok[1 + k], std::string(kNames[k]) + " on " + where);
    }
    MiddleburyView view;
    view.name = tok[0];
    Eigen::Matrix4d T_cam_world = Eigen::Matrix4d::Identity();
    for (int k = 0; k < 9; ++k) {
      view.K(k / 3, k % 3) = v[k];
      T_cam_world(k / 3, k % 3) = v[9 + k];
    }
    for (int k = 0; k < 3; ++k) T_cam_world(k, 3) = v[18 + k];
    try {
      view.T_world_cam = PoseFromMatrix(T_cam_world, path).inverse();
    } catch (const InputError& e) {
      throw InputError(
          path, where + " (" + view.name + "): " + std::string(e.what()).substr(path.size() + 2));
    }
    views.push_back(std::move(view));
  }
  return views;
}

MiddleburyDataset::MiddleburyDataset(const std::string& path, const DatasetConfig& config)
    : config_(config) {
  config_.Validate();
  par_path_ = FindParFile(path);
  dir_ = fs::path(par_path_).parent_path().string();
  if (dir_.empty()) dir_ = ".";
  name_ = fs::path(par_path_).stem().string();
  if (name_.size() > 4 && name_.substr(name_.size() - 4) == "_par") {
    name_ = name_.substr(0, name_.size() - 4);
  }
  if (!SceneSelected(config_, name_)) {
    throw InputError(path, "scene filter does not include '" + name_ + "'");
  }
  views_ = ReadMiddleburyParFile(par_path_);

  const std::vector<bool> usable = FindUsableViews();
  const bool converges = ConvergencePoint(views_, &convergence_point_);
  std::vector<PinholeCamera> cams;
  for (const auto& v : views_)
    cams.push_back(PinholeCamera::FromK(v.K, width_, height_, par_path_));

  for (size_t r = 0; r < views_.size(); ++r) {
    if (!usable[r]) continue;
    const std::string label = name_ + "/ref " + std::to_string(r);
    Sample sample;
    double scene_depth = 0;
    if (!ReferenceDepthRange(r, converges, label, &sample, &scene_depth)) continue;
    std::vector<double> scores(views_.size(), 0.0);
    for (size_t s = 0; s < views_.size(); ++s) {
      if (s == r || !usable[s]) continue;
      if (Baseline(views_[r].T_world_cam, views_[s].T_world_cam) <
          kMinBaselineFraction * scene_depth) {
        continue;
      }
      scores[s] = PoseScore(cams[r], views_[r].T_world_cam, cams[s], views_[s].T_world_cam,
                            scene_depth, config_.view_selection);
    }
    sample.views = PickViewsOrSkip(scores, static_cast<int>(r), config_.num_sources, label,
                                   "view(s) with a positive view score");
    if (sample.views.empty()) continue;
    samples_.push_back(std::move(sample));
  }
  RequireSamples(samples_.size(), par_path_, "reference");
}

std::vector<bool> MiddleburyDataset::FindUsableViews() {
  std::vector<bool> usable(views_.size(), true);
  for (size_t i = 0; i < views_.size(); ++i) {
    const std::string p = ImageProblem((fs::path(dir_) / views_[i].name).string());
    if (!p.empty()) {
      usable[i] = false;
      Skip(name_ + "/view " + std::to_string(i) + ": " + p + " (view not used)");
    } else if (width_ == 0) {
      const cv::Mat img = cv::imread((fs::path(dir_) / views_[i].name).string(), cv::IMREAD_COLOR);
      if (img.empty()) {
        throw InputError((fs::path(dir_) / views_[i].name).string(), "cannot decode image");
      }
      width_ = img.cols;
      height_ = img.rows;
    }
  }
  if (width_ == 0) throw InputError(par_path_, "none of the images it lists exists");
  return usable;
}

bool MiddleburyDataset::ReferenceDepthRange(size_t r, bool converges, const std::string& label,
                                            Sample* sample, double* scene_depth_out) {
  const MiddleburyOptions& mo = config_.middlebury;
  const Eigen::Vector3d bbox_center = 0.5 * (mo.bbox_min + mo.bbox_max);
  double& scene_depth = *scene_depth_out;
  if (mo.has_bounding_box) {
    double zmin = 1e300, zmax = -1e300;
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d corner((c & 1) ? mo.bbox_max.x() : mo.bbox_min.x(),
                                   (c & 2) ? mo.bbox_max.y() : mo.bbox_min.y(),
                                   (c & 4) ? mo.bbox_max.z() : mo.bbox_min.z());
      const double z = DepthIn(views_[r], corner);
      zmin = std::min(zmin, z);
      zmax = std::max(zmax, z);
    }
    if (!(zmin > 0)) {
      Skip(label + ": the bounding box is not entirely in front of this camera");
      return false;
    }
    sample->depth_min = zmin * (1 - config_.depth_margin);
    sample->depth_max = zmax * (1 + config_.depth_margin);
    scene_depth = DepthIn(views_[r], bbox_center);
  } else if (converges) {
    scene_depth = DepthIn(views_[r], convergence_point_);
    if (!(scene_depth > 0)) {
      Skip(label +
           ": the optical axes converge behind this camera; give a depth range or a "
           "bounding box");
      return false;
    }
    sample->depth_min = scene_depth * (1 - mo.convergence_relative_range);
    sample->depth_max = scene_depth * (1 + mo.convergence_relative_range);
  } else if (!config_.has_depth_range()) {
    throw InputError(par_path_,
                     "the optical axes do not converge (no object in the middle): give a depth "
                     "range (depth_min/depth_max) or a bounding box");
  }
  if (config_.has_depth_range()) {
    sample->depth_min = config_.depth_min;
    sample->depth_max = config_.depth_max;
    if (!(scene_depth > 0)) scene_depth = 0.5 * (config_.depth_min + config_.depth_max);
  }
  return true;
}

std::string MiddleburyDataset::SampleName(size_t i) const {
  CheckIndex(i);
  return name_ + "/ref " + std::to_string(samples_[i].views[0]);
}

MultiViewSample MiddleburyDataset::Load(size_t i) const {
  CheckIndex(i);
  const Sample& s = samples_[i];
  MultiViewSample out;
  out.scene = name_;
  out.name = SampleName(i);
  for (int v : s.views) {
    out.views.push_back(LoadView(v, (fs::path(dir_) / views_[v].name).string(),
                                 views_[v].T_world_cam, [&](int width, int height) {
                                   return PinholeCamera::FromK(views_[v].K, width, height,
                                                               par_path_);
                                 }));
  }
  SetSampleDepths(config_, s.depth_min, s.depth_max, &out);
  return out;
}

std::string MiddleburyDataset::Describe() const {
  std::ostringstream s;
  s << "middlebury set " << name_ << " (" << par_path_ << "): " << views_.size() << " views, "
    << samples_.size() << " sample(s) with " << config_.num_sources << " source view(s); depth "
    << "range ";
  if (config_.has_depth_range()) {
    s << config_.depth_min << ".." << config_.depth_max << " (configured)";
  } else if (config_.middlebury.has_bounding_box) {
    s << "from the bounding box (" << config_.middlebury.bbox_min.transpose() << ") - ("
      << config_.middlebury.bbox_max.transpose() << ")";
  } else {
    s << "+-" << config_.middlebury.convergence_relative_range * 100
      << "% around the optical axes' convergence point (" << convergence_point_.transpose() << ")";
  }
  s << " (" << ToString(config_.depth_sampling) << ")";
  if (!skipped().empty()) s << "; " << skipped().size() << " skipped";
  return s.str();
}

}  // namespace adaptive_mvs
