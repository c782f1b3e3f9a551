#include "adaptive_mvs/data/mvsnet_dataset.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/geometry/pose.h"

namespace adaptive_mvs {
namespace fs = std::filesystem;
namespace {

std::string Format(const char* fmt, int value) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), fmt, value);
  return buf;
}

bool IsDir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}

// Cheap check that an image can possibly be read: BlendedMVS ships some 0-byte images.
std::string ImageProblem(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return "image " + path + " is missing";
  if (fs::file_size(path, ec) == 0) return "image " + path + " is empty (0 bytes)";
  return "";
}

const char* LayoutName(MvsnetLayout layout) {
  switch (layout) {
    case MvsnetLayout::kDtuTrain:
      return "dtu-train";
    case MvsnetLayout::kDtuTest:
      return "dtu-test";
    case MvsnetLayout::kBlendedMvs:
      return "blendedmvs";
  }
  return "?";
}

// Refuses a principal point outside the image, or far off its centre on both axes.
void CheckPrincipalPoint(const PinholeCamera& camera, const cv::Mat& image,
                         const std::string& cam_path, const std::string& image_path) {
  if (camera.cx() < 0 || camera.cx() > image.cols || camera.cy() < 0 || camera.cy() > image.rows) {
    throw InputError(cam_path, "principal point (" + std::to_string(camera.cx()) + ", " +
                                   std::to_string(camera.cy()) + ") lies outside the " +
                                   std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                                   " image " + image_path + " (K at another resolution?)");
  }
  // Images resized after their cams were written (2x larger: the principal point at a
  // quarter of each side; 1.25x: at 40 %) would be used with the wrong K without a word: a
  // principal point off-centre by more than 7.5 % of the image on both axes is refused
  // (real cameras' sit within a few per cent of the centre; a resize moves both axes).
  const double off_x = std::abs(camera.cx() / image.cols - 0.5);
  const double off_y = std::abs(camera.cy() / image.rows - 0.5);
  if (off_x > 0.075 && off_y > 0.075) {
    throw InputError(cam_path, "principal point (" + std::to_string(camera.cx()) + ", " +
                                   std::to_string(camera.cy()) +
                                   ") is far from the centre "
                                   "of the " +
                                   std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                                   " image " + image_path +
                                   " on both axes: the cam file was written for images of "
                                   "another size (were the images resized?); scale K with "
                                   "them");
  }
}

// The reference's ground-truth depth and its mask: a 1-channel PFM of the image's aspect ratio.
void ReadDepthGt(const std::string& depth_path, MultiViewSample* out) {
  cv::Mat depth = ReadPfm(depth_path);
  if (depth.channels() != 1) {
    throw InputError(depth_path, "GT depth must be a 1-channel PFM (Pf), found 3 channels");
  }
  const cv::Mat& img = out->views[0].image;
  const bool same_aspect =
      std::abs(static_cast<double>(depth.cols) * img.rows -
               static_cast<double>(depth.rows) * img.cols) < 0.02 * img.cols * img.rows;
  if (!same_aspect) {
    throw InputError(depth_path, "GT depth is " + std::to_string(depth.cols) + "x" +
                                     std::to_string(depth.rows) + " but the image is " +
                                     std::to_string(img.cols) + "x" + std::to_string(img.rows) +
                                     " (aspect ratios differ)");
  }
  out->mask_gt = MakeDepthMask(depth);
  out->depth_gt = depth;
}

}  // namespace

bool MvsnetDataset::IsDtuTestScene(const std::string& dir) {
  const fs::path d(dir);
  std::error_code ec;
  return IsDir(d / "cams") && IsDir(d / "images") && fs::is_regular_file(d / "pair.txt", ec);
}

bool MvsnetDataset::IsBlendedMvsScene(const std::string& dir) {
  const fs::path d(dir);
  std::error_code ec;
  return IsDir(d / "blended_images") && fs::is_regular_file(d / "cams" / "pair.txt", ec);
}

std::string MvsnetDataset::format() const { return LayoutName(layout_); }

std::string MvsnetDataset::CamPath(const Scene& scene, int view) const {
  const std::string file = Format("%08d_cam.txt", view);
  if (layout_ == MvsnetLayout::kDtuTrain) {
    return (fs::path(root_) / "Cameras" / "train" / file).string();
  }
  return (fs::path(scene.dir) / "cams" / file).string();
}

std::string MvsnetDataset::PairPath(const Scene& scene) const {
  switch (layout_) {
    case MvsnetLayout::kDtuTrain:
      return (fs::path(root_) / "Cameras" / "pair.txt").string();
    case MvsnetLayout::kDtuTest:
      return (fs::path(scene.dir) / "pair.txt").string();
    case MvsnetLayout::kBlendedMvs:
      return (fs::path(scene.dir) / "cams" / "pair.txt").string();
  }
  return "";
}

std::string MvsnetDataset::ImagePath(const Scene& scene, int view, int light) const {
  const fs::path dir(scene.dir);
  switch (layout_) {
    case MvsnetLayout::kDtuTrain:
      return (dir / (Format("rect_%03d_", view + 1) + std::to_string(light) + "_r5000.png"))
          .string();
    case MvsnetLayout::kDtuTest: {
      const fs::path jpg = dir / "images" / Format("%08d.jpg", view);
      std::error_code ec;
      if (fs::exists(jpg, ec)) return jpg.string();
      const fs::path png = dir / "images" / Format("%08d.png", view);
      return fs::exists(png, ec) ? png.string() : jpg.string();
    }
    case MvsnetLayout::kBlendedMvs:
      return (dir / "blended_images" / Format("%08d.jpg", view)).string();
  }
  return "";
}

std::string MvsnetDataset::DepthPath(const Scene& scene, int view) const {
  switch (layout_) {
    case MvsnetLayout::kDtuTrain:
      return (fs::path(root_) / "Depths" / fs::path(scene.dir).filename() /
              Format("depth_map_%04d.pfm", view))
          .string();
    case MvsnetLayout::kDtuTest:
      return (fs::path(scene.dir) / "depths" / Format("%08d.pfm", view)).string();
    case MvsnetLayout::kBlendedMvs:
      return (fs::path(scene.dir) / "rendered_depth_maps" / Format("%08d.pfm", view)).string();
  }
  return "";
}

MvsnetDataset::MvsnetDataset(MvsnetLayout layout, const std::string& root,
                             const DatasetConfig& config)
    : layout_(layout), root_(root), config_(config) {
  config_.Validate();
  const fs::path r(root);
  if (!IsDir(r)) throw InputError(root, "dataset folder does not exist");
  std::vector<Scene> found;
  if (layout == MvsnetLayout::kDtuTrain) {
    if (!IsDir(r / "Cameras" / "train") || !IsDir(r / "Rectified")) {
      throw InputError(root,
                       "not the MVSNet DTU training layout: expected Cameras/train/, "
                       "Cameras/pair.txt and Rectified/scan*_train/ (point at the folder "
                       "holding Cameras/ and Rectified/)");
    }
    for (const fs::path d : SortedSubdirectories((r / "Rectified").string())) {
      const std::string dir_name = d.filename().string();
      const std::string suffix = "_train";
      if (dir_name.rfind("scan", 0) != 0) continue;
      std::string name = dir_name;
      if (name.size() > suffix.size() && name.substr(name.size() - suffix.size()) == suffix) {
        name = name.substr(0, name.size() - suffix.size());
      }
      if (!SceneSelected(config_, name) && !SceneSelected(config_, dir_name)) continue;
      found.push_back({name, d.string(), {}, {}});
    }
    // Scans sort as scan1, scan10, scan100 by name; by number is what users expect.
    std::stable_sort(found.begin(), found.end(), [](const Scene& a, const Scene& b) {
      auto num = [](const std::string& n) { return std::atoi(n.c_str() + 4); };
      return num(a.name) < num(b.name);
    });
  } else {
    auto is_scene = layout == MvsnetLayout::kDtuTest ? &MvsnetDataset::IsDtuTestScene
                                                     : &MvsnetDataset::IsBlendedMvsScene;
    if (is_scene(r.string())) {
      fs::path normal = fs::absolute(r).lexically_normal();
      if (normal.filename().empty()) normal = normal.parent_path();  // "scan1/" -> "scan1"
      const std::string name = normal.filename().string();
      found.push_back({name, r.string(), {}, {}});
    } else {
      for (const fs::path d : SortedSubdirectories(r.string())) {
        if (!is_scene(d.string())) continue;
        const std::string name = d.filename().string();
        if (SceneSelected(config_, name)) found.push_back({name, d.string(), {}, {}});
      }
    }
    if (found.empty() && config_.scenes.empty()) {
      throw InputError(root, layout == MvsnetLayout::kDtuTest
                                 ? "no MVSNet-format scene found: a scene folder holds cams/, "
                                   "images/ and pair.txt (point at it or at the folder above)"
                                 : "no BlendedMVS scene found: a PID folder holds "
                                   "blended_images/, cams/ and cams/pair.txt (point at it or at "
                                   "the folder above)");
    }
  }
  if (found.empty()) {
    throw InputError(root, "none of the requested scenes exists (scene filter matched nothing)");
  }
  for (auto& s : found) IndexScene(std::move(s));
  if (samples_.empty()) {
    std::string why = skipped().empty() ? "" : " First problem: " + skipped().front();
    throw InputError(root,
                     "no usable sample (" + std::to_string(skipped().size()) + " skipped)." + why);
  }
}

// Each view's cam file of a scene, read once when first asked for; a bad one only disables
// the samples that need it.
struct MvsnetDataset::CamCache {
  const MvsnetDataset& dataset;
  Scene& scene;
  std::map<int, int> cam_of_view;
  std::map<int, std::string> cam_error;

  // The index of the view's cam in scene.cams (read and added on first use), or -1 when its
  // cam file is bad (the reason in cam_error).
  int Index(int view) {
    if (auto it = cam_of_view.find(view); it != cam_of_view.end()) return it->second;
    if (cam_error.count(view)) return -1;
    const std::string path = dataset.CamPath(scene, view);
    try {
      MvsnetCam cam = ReadMvsnetCam(path);
      PoseFromMatrix(cam.T_cam_world, path);  // validates the extrinsic
      scene.view_ids.push_back(view);
      scene.cams.push_back(cam);
      return cam_of_view[view] = static_cast<int>(scene.cams.size()) - 1;
    } catch (const InputError& e) {
      cam_error[view] = e.what();
      return -1;
    }
  }
};

void MvsnetDataset::IndexScene(Scene scene) {
  const std::string pair_path = PairPath(scene);
  std::vector<PairEntry> pairs;
  try {
    pairs = ReadPairFile(pair_path);
  } catch (const InputError& e) {
    Skip(scene.name + ": whole scene skipped: " + e.what());
    return;
  }
  CamCache cams{*this, scene, {}, {}};
  const std::vector<int> lights =
      layout_ == MvsnetLayout::kDtuTrain ? config_.mvsnet.lights : std::vector<int>{-1};
  const int scene_index = static_cast<int>(scenes_.size());
  const size_t samples_before = samples_.size();
  // Sources of kept samples that were left out (a view id with no cam file or image): said
  // once per scene, not silently dropped.
  int64_t dropped_sources = 0;
  std::string first_dropped;
  for (const PairEntry& entry : pairs) {
    for (int light : lights) {
      Sample sample;
      sample.scene = scene_index;
      sample.light = light;
      int64_t left_out = 0;
      std::string first_left_out;
      if (!MakeSample(entry, pair_path, &cams, &sample, &left_out, &first_left_out)) continue;
      if (left_out > 0) {
        if (dropped_sources == 0) first_dropped = first_left_out;
        dropped_sources += left_out;
      }
      samples_.push_back(std::move(sample));
    }
  }
  if (dropped_sources > 0) {
    Skip(scene.name + ": " + std::to_string(dropped_sources) +
         " source view(s) named in pair.txt left out of samples that had enough others (first: " +
         first_dropped + ")");
  }
  if (samples_.size() == samples_before) {
    // Keep the scene only if it contributes samples, so scenes() lists usable ones.
    return;
  }
  scenes_.push_back(std::move(scene));
}

bool MvsnetDataset::MakeSample(const PairEntry& entry, const std::string& pair_path, CamCache* cams,
                               Sample* sample, int64_t* left_out, std::string* first_left_out) {
  const Scene& scene = cams->scene;
  const int light = sample->light;
  std::string label = scene.name + "/ref " + std::to_string(entry.ref);
  if (light >= 0) label += " light " + std::to_string(light);
  const int ref_cam = cams->Index(entry.ref);
  if (ref_cam < 0) {
    Skip(label + ": " + cams->cam_error[entry.ref]);
    return false;
  }
  const MvsnetCam& rc = scene.cams[ref_cam];
  if (!config_.has_depth_range() && (!(rc.depth_min > 0) || !(rc.depth_interval > 0))) {
    std::ostringstream s;
    s << label << ": DEPTH_MIN " << rc.depth_min << " / DEPTH_INTERVAL " << rc.depth_interval
      << " in " << CamPath(scene, entry.ref) << " (both must be positive)";
    Skip(s.str());
    return false;
  }
  if (const std::string p = ImageProblem(ImagePath(scene, entry.ref, light)); !p.empty()) {
    Skip(label + ": reference " + p);
    return false;
  }
  sample->views.push_back(entry.ref);
  sample->cam_index.push_back(ref_cam);
  std::string last_problem;
  for (const auto& [src, score] : entry.sources) {
    if (static_cast<int>(sample->views.size()) > config_.num_sources) break;
    if (src == entry.ref) continue;
    const int c = cams->Index(src);
    if (c < 0) {
      last_problem = cams->cam_error[src];
      if ((*left_out)++ == 0)
        *first_left_out = label + ": source " + std::to_string(src) + ": " + last_problem;
      continue;
    }
    if (const std::string p = ImageProblem(ImagePath(scene, src, light)); !p.empty()) {
      last_problem = p;
      if ((*left_out)++ == 0)
        *first_left_out = label + ": source " + std::to_string(src) + ": " + p;
      continue;
    }
    sample->views.push_back(src);
    sample->cam_index.push_back(c);
  }
  const int usable = static_cast<int>(sample->views.size()) - 1;
  if (usable < config_.num_sources) {
    std::ostringstream s;
    s << label << ": only " << usable << " usable source view(s) of " << entry.sources.size()
      << " in " << pair_path << ", need " << config_.num_sources;
    if (!last_problem.empty()) s << " (" << last_problem << ")";
    Skip(s.str());
    return false;
  }
  return true;
}

std::string MvsnetDataset::SampleName(size_t i) const {
  CheckIndex(i);
  const Sample& s = samples_[i];
  std::string name = scenes_[s.scene].name + "/ref " + std::to_string(s.views[0]);
  if (s.light >= 0) name += " light " + std::to_string(s.light);
  return name;
}

std::vector<std::string> MvsnetDataset::scenes() const {
  std::vector<std::string> names;
  for (const auto& s : scenes_) names.push_back(s.name);
  return names;
}

MultiViewSample MvsnetDataset::Load(size_t i) const {
  CheckIndex(i);
  const Sample& s = samples_[i];
  const Scene& scene = scenes_[s.scene];
  MultiViewSample out;
  out.scene = scene.name;
  out.name = SampleName(i);
  for (size_t v = 0; v < s.views.size(); ++v) {
    const MvsnetCam& cam = scene.cams[s.cam_index[v]];
    const std::string cam_path = CamPath(scene, s.views[v]);
    ViewData view;
    view.id = s.views[v];
    view.image_path = ImagePath(scene, s.views[v], s.light);
    view.image = ReadRgbImage(view.image_path);
    Eigen::Matrix3d K = cam.K;
    if (layout_ == MvsnetLayout::kDtuTrain) K.topRows<2>() *= config_.mvsnet.dtu_train_k_scale;
    view.camera = PinholeCamera::FromK(K, view.image.cols, view.image.rows, cam_path);
    CheckPrincipalPoint(view.camera, view.image, cam_path, view.image_path);
    view.T_world_cam = PoseFromMatrix(cam.T_cam_world, cam_path).inverse();
    out.views.push_back(std::move(view));
  }
  const MvsnetCam& ref = scene.cams[s.cam_index[0]];
  if (config_.has_depth_range()) {
    out.depth_hypotheses = ConfiguredDepthHypotheses(config_, config_.depth_min, config_.depth_max);
  } else {
    const int d = config_.num_depths > 0 ? config_.num_depths
                  : ref.depth_num > 0    ? ref.depth_num
                                         : DatasetConfig::kDefaultNumDepths;
    try {
      out.depth_hypotheses =
          MvsnetDepthHypotheses(ref.depth_min, ref.depth_interval * config_.interval_scale, d);
    } catch (const InputError& e) {
      throw InputError(CamPath(scene, s.views[0]), e.what());
    }
  }
  out.depth_min = out.depth_hypotheses.front();
  out.depth_max = out.depth_hypotheses.back();
  if (config_.load_depth_gt) {
    const std::string depth_path = DepthPath(scene, s.views[0]);
    std::error_code ec;
    if (fs::is_regular_file(depth_path, ec)) ReadDepthGt(depth_path, &out);
  }
  return out;
}

std::string MvsnetDataset::Describe() const {
  std::ostringstream s;
  s << format() << " dataset at " << root_ << ": " << scenes_.size() << " scene(s), "
    << samples_.size() << " sample(s) with " << config_.num_sources << " source view(s)";
  if (config_.has_depth_range()) {
    s << ", depth range " << config_.depth_min << ".." << config_.depth_max << " ("
      << ToString(config_.depth_sampling) << ")";
  } else {
    s << ", hypotheses DEPTH_MIN + i * DEPTH_INTERVAL * " << config_.interval_scale;
  }
  if (layout_ == MvsnetLayout::kDtuTrain) {
    s << ", lights";
    for (int l : config_.mvsnet.lights) s << " " << l;
    s << ", K scaled x" << config_.mvsnet.dtu_train_k_scale << " to image resolution";
  }
  if (!skipped().empty()) s << "; " << skipped().size() << " skipped";
  return s.str();
}

}  // namespace adaptive_mvs
