#include "adaptive_mvs/data/colmap_dataset.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/view_selection.h"

namespace adaptive_mvs {
namespace fs = std::filesystem;
namespace {

struct Line {
  int number = 0;
  std::string text;
  std::vector<std::string> tokens;
};

std::vector<std::string> Split(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> tok;
  std::string t;
  while (in >> t) tok.push_back(t);
  return tok;
}

// All lines but comments; blank lines are kept because images.txt writes an empty
// POINTS2D line for an image without observations.
std::vector<Line> ReadLines(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open COLMAP " + what + " (missing or unreadable)");
  std::vector<Line> lines;
  std::string text;
  for (int n = 1; std::getline(in, text); ++n) {
    if (!text.empty() && text.back() == '\r') text.pop_back();
    const size_t first = text.find_first_not_of(" \t");
    if (first != std::string::npos && text[first] == '#') continue;
    lines.push_back({n, text, Split(text)});
  }
  return lines;
}

long ParseInteger(const std::string& path, const std::string& token, const std::string& what) {
  const double v = ParseNumberToken(path, token, what);
  if (v != std::floor(v) || std::abs(v) > 9e15) {
    throw InputError(path, "expected a whole number for " + what + ", found '" + token + "'");
  }
  return static_cast<long>(v);
}

std::string ImageProblem(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return "image " + path + " is missing";
  if (fs::file_size(path, ec) == 0) return "image " + path + " is empty (0 bytes)";
  return "";
}

// The name of a COLMAP workspace: the folder of the model, above sparse/ and sparse/0.
std::string WorkspaceName(const fs::path& model) {
  fs::path workspace = fs::absolute(model).lexically_normal();
  if (workspace.filename().empty()) workspace = workspace.parent_path();
  if (workspace.filename() == "0" || workspace.filename() == "sparse") {
    workspace = workspace.parent_path();
    if (workspace.filename() == "sparse") workspace = workspace.parent_path();
  }
  return workspace.filename().string();
}

// The images folder: the configured one, else images/ beside the model (or above, or in it).
std::string FindImagesDir(const DatasetConfig& config, const fs::path& model,
                          const std::string& model_dir) {
  std::error_code ec;
  std::string images_dir;
  if (!config.colmap.images_dir.empty()) {
    images_dir = config.colmap.images_dir;
    if (!fs::is_directory(images_dir, ec)) {
      throw InputError(images_dir, "images folder does not exist");
    }
  } else {
    const fs::path abs_model = fs::absolute(model).lexically_normal();
    for (const fs::path& c :
         {abs_model.parent_path() / "images", abs_model.parent_path().parent_path() / "images",
          abs_model / "images"}) {
      if (fs::is_directory(c, ec)) {
        images_dir = c.string();
        break;
      }
    }
    if (images_dir.empty()) {
      throw InputError(model_dir,
                       "no images/ folder beside the model (as in COLMAP's "
                       "undistorted workspace); give the images folder explicitly");
    }
  }
  return images_dir;
}

// Why reference `ref` has no automatic depth range: points behind it, or too few points.
std::string NoDepthRangeReason(const std::string& label, const ColmapImage& ref,
                               const std::vector<double>& depths, int min_points) {
  const size_t behind = static_cast<size_t>(
      std::count_if(depths.begin(), depths.end(), [](double z) { return !(z > 0); }));
  if (behind > 0) {
    return label + " (" + ref.name + "): " + std::to_string(behind) + " of its " +
           std::to_string(depths.size()) +
           " observed 3D points lie behind the camera (z <= "
           "0), " +
           std::to_string(depths.size() - behind) + " in front, need " +
           std::to_string(min_points) +
           ": its pose or the points are wrong (an inverted pose, or images.txt and "
           "points3D.txt from different models?)";
  }
  return label + " (" + ref.name + "): only " + std::to_string(depths.size()) +
         " observed 3D point(s), need " + std::to_string(min_points) +
         " for an automatic depth range";
}

}  // namespace

std::map<int, ColmapCamera> ReadColmapCameras(const std::string& path) {
  std::map<int, ColmapCamera> cameras;
  for (const Line& l : ReadLines(path, "cameras file")) {
    if (l.tokens.empty()) continue;
    const std::string where = "line " + std::to_string(l.number);
    if (l.tokens.size() < 4) {
      throw InputError(path, where + ": expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[], found " +
                                 std::to_string(l.tokens.size()) + " fields");
    }
    ColmapCamera cam;
    cam.id = static_cast<int>(ParseInteger(path, l.tokens[0], "CAMERA_ID on " + where));
    cam.model = l.tokens[1];
    const long w = ParseInteger(path, l.tokens[2], "WIDTH on " + where);
    const long h = ParseInteger(path, l.tokens[3], "HEIGHT on " + where);
    size_t needed = 0;
    if (cam.model == "PINHOLE") {
      needed = 4;
    } else if (cam.model == "SIMPLE_PINHOLE") {
      needed = 3;
    } else {
      throw InputError(path, where + ": camera " + l.tokens[0] + " uses the " + cam.model +
                                 " model; only PINHOLE and SIMPLE_PINHOLE are supported. Run "
                                 "`colmap image_undistorter` first and load its output.");
    }
    if (l.tokens.size() != 4 + needed) {
      throw InputError(path, where + ": a " + cam.model + " camera has " + std::to_string(needed) +
                                 " parameters, found " + std::to_string(l.tokens.size() - 4));
    }
    std::vector<double> p;
    for (size_t k = 4; k < l.tokens.size(); ++k) {
      p.push_back(ParseNumberToken(path, l.tokens[k], "a camera parameter on " + where));
    }
    const double fx = p[0], fy = needed == 4 ? p[1] : p[0];
    const double cx = p[needed - 2], cy = p[needed - 1];
    if (w <= 0 || h <= 0 || !(fx > 0) || !(fy > 0)) {
      throw InputError(path, where + ": width, height and focal length must be positive");
    }
    cam.camera =
        PinholeCamera(fx, fy, cx - 0.5, cy - 0.5, static_cast<int>(w), static_cast<int>(h));
    if (!cameras.emplace(cam.id, cam).second) {
      throw InputError(path, where + ": duplicate CAMERA_ID " + l.tokens[0]);
    }
  }
  if (cameras.empty()) throw InputError(path, "no camera in the COLMAP cameras file");
  return cameras;
}

std::vector<ColmapImage> ReadColmapImages(const std::string& path) {
  const std::vector<Line> lines = ReadLines(path, "images file");
  std::vector<ColmapImage> images;
  std::set<int> ids;
  for (size_t i = 0; i < lines.size(); ++i) {
    const Line& l = lines[i];
    if (l.tokens.empty()) continue;
    const std::string where = "line " + std::to_string(l.number);
    if (l.tokens.size() < 10) {
      throw InputError(path, where +
                                 ": expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, "
                                 "found " +
                                 std::to_string(l.tokens.size()) + " fields");
    }
    ColmapImage img;
    img.id = static_cast<int>(ParseInteger(path, l.tokens[0], "IMAGE_ID on " + where));
    double v[7];
    static const char* kNames[] = {"QW", "QX", "QY", "QZ", "TX", "TY", "TZ"};
    for (int k = 0; k < 7; ++k) {
      v[k] = ParseNumberToken(path, l.tokens[1 + k], std::string(kNames[k]) + " on " + where);
    }
    img.camera_id = static_cast<int>(ParseInteger(path, l.tokens[8], "CAMERA_ID on " + where));
    // NAME is the rest of the line (it may contain spaces). The fields are separated by any
    // white space, as the tokens were split.
    const char* kSpace = " \t\r\n\v\f";
    size_t pos = 0;
    for (int k = 0; k < 9; ++k) {
      pos = l.text.find_first_not_of(kSpace, pos);
      pos = l.text.find_first_of(kSpace, pos);
    }
    img.name = l.text.substr(l.text.find_first_not_of(kSpace, pos));
    img.name = img.name.substr(0, img.name.find_last_not_of(kSpace) + 1);
    Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
    if (std::abs(q.norm() - 1.0) > 1e-3) {
      throw InputError(path, where + ": quaternion QW QX QY QZ has norm " +
                                 std::to_string(q.norm()) + ", expected 1");
    }
    Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
    T_cam_world.linear() = q.normalized().toRotationMatrix();
    T_cam_world.translation() = Eigen::Vector3d(v[4], v[5], v[6]);
    img.T_world_cam = T_cam_world.inverse();
    if (!ids.insert(img.id).second) {
      throw InputError(path, where + ": duplicate IMAGE_ID " + l.tokens[0]);
    }
    // The next line (possibly empty) lists the 2D points; a missing last one means none.
    if (i + 1 < lines.size()) {
      const Line& pl = lines[++i];
      const std::string pwhere = "line " + std::to_string(pl.number);
      if (pl.tokens.size() % 3 != 0) {
        throw InputError(path, pwhere + ": POINTS2D must be (X, Y, POINT3D_ID) triples, found " +
                                   std::to_string(pl.tokens.size()) +
                                   " values (is the points "
                                   "line of image " +
                                   l.tokens[0] + " missing?)");
      }
      for (size_t k = 0; k < pl.tokens.size(); k += 3) {
        ParseNumberToken(path, pl.tokens[k], "X on " + pwhere);
        ParseNumberToken(path, pl.tokens[k + 1], "Y on " + pwhere);
        const long id = ParseInteger(path, pl.tokens[k + 2], "POINT3D_ID on " + pwhere);
        if (id >= 0) img.point3d_ids.push_back(id);
      }
    }
    images.push_back(std::move(img));
  }
  if (images.empty()) throw InputError(path, "no image in the COLMAP images file");
  return images;
}

std::unordered_map<long, Eigen::Vector3d> ReadColmapPoints3D(const std::string& path) {
  std::unordered_map<long, Eigen::Vector3d> points;
  for (const Line& l : ReadLines(path, "points3D file")) {
    if (l.tokens.empty()) continue;
    const std::string where = "line " + std::to_string(l.number);
    if (l.tokens.size() < 8 || (l.tokens.size() - 8) % 2 != 0) {
      throw InputError(path, where +
                                 ": expected POINT3D_ID X Y Z R G B ERROR and "
                                 "(IMAGE_ID, POINT2D_IDX) pairs, found " +
                                 std::to_string(l.tokens.size()) + " fields");
    }
    const long id = ParseInteger(path, l.tokens[0], "POINT3D_ID on " + where);
    Eigen::Vector3d p;
    for (int k = 0; k < 3; ++k) {
      p[k] =
          ParseNumberToken(path, l.tokens[1 + k], std::string("XYZ").substr(k, 1) + " on " + where);
    }
    if (!points.emplace(id, p).second) {
      throw InputError(path, where + ": duplicate POINT3D_ID " + l.tokens[0]);
    }
  }
  return points;
}

std::string FindColmapModel(const std::string& path) {
  std::error_code ec;
  const fs::path p(path);
  if (fs::is_regular_file(p, ec)) return FindColmapModel(p.parent_path().string());
  if (!fs::is_directory(p, ec)) throw InputError(path, "COLMAP model folder does not exist");
  for (const fs::path& m : {p, p / "sparse", p / "sparse" / "0"}) {
    if (fs::is_regular_file(m / "cameras.txt", ec)) return m.string();
    if (fs::is_regular_file(m / "cameras.bin", ec)) {
      throw InputError(m.string(),
                       "binary COLMAP model (cameras.bin); convert it to text with `colmap "
                       "model_converter --input_path " +
                           m.string() + " --output_path " + m.string() + " --output_type TXT`");
    }
  }
  throw InputError(path,
                   "no COLMAP model: expected cameras.txt, images.txt and points3D.txt "
                   "here, in sparse/ or in sparse/0/");
}

ColmapDataset::ColmapDataset(const std::string& path, const DatasetConfig& config)
    : config_(config) {
  config_.Validate();
  model_dir_ = FindColmapModel(path);
  const fs::path model(model_dir_);
  name_ = WorkspaceName(model);
  if (!SceneSelected(config_, name_)) {
    throw InputError(path, "scene filter does not include '" + name_ + "'");
  }
  std::error_code ec;
  for (const char* f : {"images.txt", "points3D.txt"}) {
    if (!fs::is_regular_file(model / f, ec)) {
      throw InputError((model / f).string(),
                       "missing: a COLMAP text model needs cameras.txt, images.txt and "
                       "points3D.txt in one folder");
    }
  }
  cameras_ = ReadColmapCameras((model / "cameras.txt").string());
  images_ = ReadColmapImages((model / "images.txt").string());
  const auto points = ReadColmapPoints3D((model / "points3D.txt").string());
  num_points_ = points.size();
  for (const auto& img : images_) {
    if (!cameras_.count(img.camera_id)) {
      throw InputError((model / "images.txt").string(), "image " + std::to_string(img.id) + " (" +
                                                            img.name + ") refers to CAMERA_ID " +
                                                            std::to_string(img.camera_id) +
                                                            ", which cameras.txt does not define");
    }
  }

  images_dir_ = FindImagesDir(config_, model, model_dir_);

  // Inverted index: for every 3D point the images that observe it.
  std::unordered_map<long, std::vector<int>> observers;
  const std::vector<bool> usable = IndexObservers(points, &observers);
  for (size_t r = 0; r < images_.size(); ++r) {
    if (!usable[r]) continue;
    const ColmapImage& ref = images_[r];
    const std::string label = name_ + "/ref " + std::to_string(ref.id);
    std::vector<std::vector<Eigen::Vector3d>> shared(images_.size());
    std::vector<double> depths;
    SharedPoints(r, points, observers, &shared, &depths);
    Sample sample;
    if (config_.has_depth_range()) {
      sample.depth_min = config_.depth_min;
      sample.depth_max = config_.depth_max;
    } else if (!RobustDepthRange(depths, config_.depth_percentile_low,
                                 config_.depth_percentile_high, config_.depth_margin,
                                 &sample.depth_min, &sample.depth_max,
                                 std::max(1, config_.colmap.min_points))) {
      Skip(NoDepthRangeReason(label, ref, depths, config_.colmap.min_points));
      continue;
    }
    std::vector<double> scores(images_.size(), 0.0);
    const Eigen::Vector3d c_ref = ref.T_world_cam.translation();
    for (size_t s = 0; s < images_.size(); ++s) {
      if (s == r || !usable[s] || shared[s].empty()) continue;
      scores[s] = TriangulationScore(c_ref, images_[s].T_world_cam.translation(), shared[s],
                                     config_.view_selection);
    }
    sample.views = PickViewsOrSkip(scores, static_cast<int>(r), config_.num_sources,
                                   label + " (" + ref.name + ")",
                                   "image(s) share 3D points with it at a useful angle");
    if (sample.views.empty()) continue;
    samples_.push_back(std::move(sample));
  }
  RequireSamples(samples_.size(), model_dir_, "reference");
}

std::vector<bool> ColmapDataset::IndexObservers(
    const std::unordered_map<long, Eigen::Vector3d>& points,
    std::unordered_map<long, std::vector<int>>* observers) {
  std::vector<bool> usable(images_.size(), true);
  for (size_t i = 0; i < images_.size(); ++i) {
    const std::string p = ImageProblem((fs::path(images_dir_) / images_[i].name).string());
    if (!p.empty()) {
      usable[i] = false;
      Skip(name_ + "/image " + std::to_string(images_[i].id) + ": " + p + " (view not used)");
      continue;
    }
    std::set<long> unique(images_[i].point3d_ids.begin(), images_[i].point3d_ids.end());
    images_[i].point3d_ids.assign(unique.begin(), unique.end());
    for (long id : images_[i].point3d_ids) {
      if (points.count(id)) (*observers)[id].push_back(static_cast<int>(i));
    }
  }
  return usable;
}

void ColmapDataset::SharedPoints(size_t r, const std::unordered_map<long, Eigen::Vector3d>& points,
                                 const std::unordered_map<long, std::vector<int>>& observers,
                                 std::vector<std::vector<Eigen::Vector3d>>* shared,
                                 std::vector<double>* depths) const {
  const ColmapImage& ref = images_[r];
  const Eigen::Isometry3d T_ref_world = ref.T_world_cam.inverse();
  for (long id : ref.point3d_ids) {
    auto it = observers.find(id);
    if (it == observers.end()) continue;
    const Eigen::Vector3d& X = points.at(id);
    depths->push_back((T_ref_world * X).z());
    for (int o : it->second) {
      if (o != static_cast<int>(r)) (*shared)[o].push_back(X);
    }
  }
}

std::string ColmapDataset::SampleName(size_t i) const {
  CheckIndex(i);
  return name_ + "/ref " + std::to_string(images_[samples_[i].views[0]].id);
}

MultiViewSample ColmapDataset::Load(size_t i) const {
  CheckIndex(i);
  const Sample& s = samples_[i];
  MultiViewSample out;
  out.scene = name_;
  out.name = SampleName(i);
  for (int v : s.views) {
    const ColmapImage& img = images_[v];
    const std::string path = (fs::path(images_dir_) / img.name).string();
    const PinholeCamera& cam = cameras_.at(img.camera_id).camera;
    out.views.push_back(LoadView(img.id, path, img.T_world_cam, [&](int width, int height) {
      if (width == cam.width() && height == cam.height()) return cam;
      if (std::abs(static_cast<double>(width) * cam.height() -
                   static_cast<double>(height) * cam.width()) < 0.01 * cam.width() * cam.height()) {
        return cam.Resized(width, height);  // a downscaled copy
      }
      throw InputError(path, "image is " + std::to_string(width) + "x" + std::to_string(height) +
                                 " but camera " + std::to_string(img.camera_id) + " is " +
                                 cam.ToString());
    }));
  }
  SetSampleDepths(config_, s.depth_min, s.depth_max, &out);
  return out;
}

std::string ColmapDataset::Describe() const {
  std::ostringstream s;
  s << "colmap model " << model_dir_ << " (images in " << images_dir_ << "): " << cameras_.size()
    << " camera(s), " << images_.size() << " image(s), " << num_points_ << " 3D points; "
    << samples_.size() << " sample(s) with " << config_.num_sources
    << " source view(s) chosen by shared points; depth range ";
  if (config_.has_depth_range()) {
    s << config_.depth_min << ".." << config_.depth_max << " (configured)";
  } else {
    s << "per image from its points' depths";
  }
  s << " (" << ToString(config_.depth_sampling) << ")";
  if (!skipped().empty()) s << "; " << skipped().size() << " skipped";
  return s.str();
}

}  // namespace adaptive_mvs
