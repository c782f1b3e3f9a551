#include "adaptive_mvs/data/tum_rgbd_dataset.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <tuple>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"

namespace adaptive_mvs {
namespace fs = std::filesystem;
namespace {

constexpr const char* kIntrinsicsHint =
    "--color-intrinsics fx fy cx cy (TUM's published colour intrinsics: fr1 517.3 516.5 318.6 "
    "255.3, fr2 520.9 521.0 325.1 249.7, fr3 535.4 539.2 320.1 247.6)";

struct TextLine {
  int number = 0;  // 1-based, as an editor shows it
  std::vector<std::string> tokens;
};

std::string At(const std::string& path, int line) { return path + ":" + std::to_string(line); }

bool IsComment(const std::string& line) {
  const size_t first = line.find_first_not_of(" \t\r");
  return first == std::string::npos || line[first] == '#';
}

// The lines of a TUM text file that are neither blank nor `#` comments, split at white space.
std::vector<TextLine> ReadDataLines(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open " + what + " (missing or unreadable)");
  std::vector<TextLine> lines;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (IsComment(line)) continue;
    TextLine l;
    l.number = number;
    std::istringstream tokens(line);
    for (std::string t; tokens >> t;) l.tokens.push_back(t);
    lines.push_back(std::move(l));
  }
  return lines;
}

// The `#` lines at the top of a file (TUM's name the bag they came from), "" if unreadable.
std::string HeaderComments(const std::string& path) {
  std::ifstream in(path);
  std::string text, line;
  while (std::getline(in, line) && IsComment(line)) text += line + "\n";
  return text;
}

std::string Joined(const std::vector<std::string>& tokens) {
  std::string s;
  for (const auto& t : tokens) s += (s.empty() ? "" : " ") + t;
  return s;
}

// tx ty tz qx qy qz qw from tokens[first..first+6].
Eigen::Isometry3d PoseFromTokens(const std::vector<std::string>& tokens, size_t first,
                                 const std::string& source, double quaternion_tolerance) {
  static const char* kNames[] = {"tx", "ty", "tz", "qx", "qy", "qz", "qw"};
  double v[7];
  for (int i = 0; i < 7; ++i) v[i] = ParseNumberToken(source, tokens[first + i], kNames[i]);
  const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
  const double norm = q.norm();
  if (std::abs(norm - 1) > quaternion_tolerance) {
    std::ostringstream s;
    s << "quaternion (qx qy qz qw) = (" << v[3] << " " << v[4] << " " << v[5] << " " << v[6]
      << ") has norm " << norm << ", not 1 within " << quaternion_tolerance
      << ": not a rotation (a TUM pose is 'tx ty tz qx qy qz qw')";
    throw InputError(source, s.str());
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
  return T;
}

// For each colour image the index of its depth image, or -1: one to one, the pairs closest in
// time first, none further apart than max_gap (what the benchmark's own association does).
std::vector<int> MatchNearest(const std::vector<TumListEntry>& rgb,
                              const std::vector<TumListEntry>& depth, double max_gap) {
  std::vector<size_t> by_stamp(depth.size());
  for (size_t j = 0; j < depth.size(); ++j) by_stamp[j] = j;
  std::stable_sort(by_stamp.begin(), by_stamp.end(),
                   [&](size_t a, size_t b) { return depth[a].stamp < depth[b].stamp; });
  std::vector<double> stamps;
  for (size_t j : by_stamp) stamps.push_back(depth[j].stamp);
  std::vector<std::tuple<double, size_t, size_t>> candidates;  // |dt|, rgb, depth
  for (size_t i = 0; i < rgb.size(); ++i) {
    auto k = std::lower_bound(stamps.begin(), stamps.end(), rgb[i].stamp - max_gap);
    for (; k != stamps.end() && *k <= rgb[i].stamp + max_gap; ++k) {
      const size_t j = by_stamp[k - stamps.begin()];
      candidates.emplace_back(std::abs(depth[j].stamp - rgb[i].stamp), i, j);
    }
  }
  std::sort(candidates.begin(), candidates.end());
  std::vector<int> match(rgb.size(), -1);
  std::vector<bool> used(depth.size(), false);
  for (const auto& [dt, i, j] : candidates) {
    if (match[i] >= 0 || used[j]) continue;
    match[i] = static_cast<int>(j);
    used[j] = true;
  }
  return match;
}

// groundtruth.txt, or the one *.gt.freiburg file (ICL-NUIM), or `name` when given.
std::string GroundTruthPath(const std::string& dir, const std::string& name) {
  const fs::path root(dir);
  if (!name.empty()) return (root / name).string();
  std::error_code ec;
  const fs::path standard = root / "groundtruth.txt";
  if (fs::is_regular_file(standard, ec)) return standard.string();
  std::vector<std::string> found;
  for (fs::directory_iterator it(root, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string file = it->path().filename().string();
    const std::string suffix = ".gt.freiburg";
    if (file.size() > suffix.size() &&
        file.compare(file.size() - suffix.size(), suffix.size(), suffix) == 0) {
      found.push_back(it->path().string());
    }
  }
  if (found.size() > 1) {
    std::sort(found.begin(), found.end());
    throw InputError(dir, "holds " + std::to_string(found.size()) +
                              " *.gt.freiburg trajectories (" + found[0] + ", " + found[1] +
                              ", ...); name the one to use (groundtruth_file=...)");
  }
  return found.empty() ? standard.string() : found.front();
}

std::string Seconds(double s) {
  std::ostringstream o;
  o << s << " s";
  return o.str();
}

// The index files of a TUM RGB-D sequence and which of them are there.
struct TumPaths {
  std::string rgb, depth, gt, assoc;
  bool has_assoc = false, has_gt = false;
};

// Finds the index files of the sequence in `dir`; throws InputError when the ones it needs are
// missing.
TumPaths FindTumFiles(const std::string& dir, const TumOptions& opt) {
  const fs::path root(dir);
  TumPaths paths;
  paths.rgb = (root / "rgb.txt").string();
  paths.depth = (root / "depth.txt").string();
  paths.gt = GroundTruthPath(dir, opt.groundtruth_file);
  std::error_code ec;
  paths.assoc = (root / "associated.txt").string();
  if (!fs::is_regular_file(paths.assoc, ec)) paths.assoc = (root / "associations.txt").string();
  paths.has_assoc = opt.use_associated && fs::is_regular_file(paths.assoc, ec);
  paths.has_gt = fs::is_regular_file(paths.gt, ec);
  if (!paths.has_assoc &&
      !(fs::is_regular_file(paths.rgb, ec) && fs::is_regular_file(paths.depth, ec))) {
    throw InputError(dir,
                     "not a TUM RGB-D sequence: it needs rgb.txt and depth.txt (or associated.txt) "
                     "beside groundtruth.txt, rgb/ and depth/");
  }
  if (!paths.has_gt && !paths.has_assoc) {
    throw InputError(paths.gt,
                     "missing: a TUM RGB-D sequence needs the camera poses in "
                     "groundtruth.txt ('timestamp tx ty tz qx qy qz qw' per line)");
  }
  return paths;
}

// The colour intrinsics fx, fy, cx, cy, the TUM camera (1..3, 0 = not a TUM camera) and where
// they come from, for Describe().
struct TumIntrinsics {
  Eigen::Vector4d k;
  int camera_number = 0;
  std::string source;
};

// Intrinsics when the configuration names no camera: the TUM camera named by the folder or by
// the `# file:` headers of the index files, or ICL-NUIM's by the name of the ground truth.
TumIntrinsics DetectIntrinsics(const std::string& dir, const std::string& name,
                               const TumPaths& paths) {
  TumIntrinsics in;
  std::string from = "the folder name '" + name + "'";
  in.camera_number = TumCameraNumber(name);
  for (const std::string& p : {paths.rgb, paths.depth, paths.gt}) {
    if (in.camera_number != 0) break;
    in.camera_number = TumCameraNumber(HeaderComments(p));
    from = fs::path(p).filename().string() + "'s header";
  }
  const std::string gt_name = fs::path(paths.gt).filename().string();
  const bool icl = in.camera_number == 0 && gt_name.size() > 12 &&
                   gt_name.compare(gt_name.size() - 12, 12, ".gt.freiburg") == 0;
  if (icl) {
    in.k = {481.20, -480.00, 319.5, 239.5};
    in.source = "ICL-NUIM's TUM-format intrinsics, from the ground truth's name '" + gt_name + "'";
  } else if (in.camera_number == 0) {
    throw InputError(dir,
                     "cannot tell which TUM camera (freiburg1, 2 or 3) recorded this "
                     "sequence: neither the folder name '" +
                         name +
                         "' nor the `# file:` headers of rgb.txt, depth.txt and groundtruth.txt "
                         "name one. Pass " +
                         kIntrinsicsHint);
  }
  if (!icl) {
    in.k = TumColorIntrinsics(in.camera_number);
    in.source = "published K of freiburg" + std::to_string(in.camera_number) + ", from " + from;
  }
  return in;
}

// Intrinsics first: without them nothing else matters. As given, of the named camera, or
// detected.
TumIntrinsics ChooseIntrinsics(const DatasetConfig& config, const std::string& dir,
                               const std::string& name, const TumPaths& paths) {
  const TumOptions& opt = config.tum;
  TumIntrinsics in;
  if (config.rgbd.has_color_intrinsics()) {
    in.k = {config.rgbd.color_fx, config.rgbd.color_fy, config.rgbd.color_cx, config.rgbd.color_cy};
    in.source = "as given";
  } else if (opt.camera == "ros-default") {
    in.k = {525.0, 525.0, 319.5, 239.5};
    in.source = "ROS's default Kinect intrinsics (camera ros-default)";
  } else if (opt.camera == "icl-nuim") {
    in.k = {481.20, -480.00, 319.5, 239.5};
    in.source = "ICL-NUIM's TUM-format intrinsics (camera icl-nuim)";
  } else if (!opt.camera.empty()) {
    in.camera_number = opt.camera[2] - '0';
    in.k = TumColorIntrinsics(in.camera_number);
    in.source = "published K of freiburg" + std::to_string(in.camera_number) + " (camera " +
                opt.camera + ")";
  } else {
    in = DetectIntrinsics(dir, name, paths);
  }
  return in;
}

// The lens distortion to undo (zero unless undistort is on, which replaces the intrinsics by
// the published ones of the camera); throws InputError when it is not known.
Eigen::Matrix<double, 5, 1> ChooseDistortion(const DatasetConfig& config, const std::string& dir,
                                             const std::string& name, TumIntrinsics* in) {
  Eigen::Matrix<double, 5, 1> distortion = Eigen::Matrix<double, 5, 1>::Zero();
  const int distortion_camera = in->camera_number != 0 ? in->camera_number : TumCameraNumber(name);
  if (config.tum.undistort) {
    if (distortion_camera != 1 && distortion_camera != 2) {
      throw InputError(dir,
                       "undistort: the lens distortion of this sequence's camera is not "
                       "known (TUM publishes it for freiburg1 and freiburg2; freiburg3 "
                       "and ICL-NUIM images are undistorted already). Leave undistort off");
    }
    distortion = TumColorDistortion(distortion_camera);
    if (!config.rgbd.has_color_intrinsics()) in->k = TumColorIntrinsics(distortion_camera);
    in->source = "published K of freiburg" + std::to_string(distortion_camera) +
                 ", images undistorted with its published distortion";
  } else if (distortion_camera == 1 || distortion_camera == 2) {
    in->source += "; lens distortion not corrected (undistort off)";
  }
  return distortion;
}

// A colour-depth pair of the index, with its pose when it has one.
struct Candidate {
  double stamp = 0;
  std::string rgb, depth;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  bool has_pose = false;
};

// The pairs of associated.txt: 't_rgb rgb t_depth depth' lines, or the same after a pose
// 't_gt tx ty tz qx qy qz qw' (used when there is no groundtruth.txt to interpolate in).
std::vector<Candidate> ReadAssociations(const TumPaths& paths, const TumOptions& opt) {
  std::vector<Candidate> candidates;
  for (const TextLine& l : ReadDataLines(paths.assoc, "TUM association file")) {
    const std::string source = At(paths.assoc, l.number);
    const size_t n = l.tokens.size();
    if (n != 12 && n != 4) {
      throw InputError(source,
                       "expected 't_gt tx ty tz qx qy qz qw t_rgb rgb/... t_depth depth/...' "
                       "or 't_rgb rgb/... t_depth depth/...', found " +
                           std::to_string(n) + " fields: '" + Joined(l.tokens) + "'");
    }
    Candidate c;
    const size_t f = n == 12 ? 8 : 0;
    // ICL-NUIM writes 't_depth depth/... t_rgb rgb/...': the folder names say which is which.
    const bool depth_first =
        l.tokens[f + 1].rfind("depth", 0) == 0 && l.tokens[f + 3].rfind("rgb", 0) == 0;
    const size_t colour = depth_first ? f + 2 : f, depth = depth_first ? f : f + 2;
    c.stamp = ParseNumberToken(source, l.tokens[colour], "the colour timestamp");
    ParseNumberToken(source, l.tokens[depth], "the depth timestamp");
    c.rgb = l.tokens[colour + 1];
    c.depth = l.tokens[depth + 1];
    if (n == 12) {
      const Eigen::Isometry3d T = PoseFromTokens(l.tokens, 1, source, opt.quaternion_tolerance);
      const double t_gt = ParseNumberToken(source, l.tokens[0], "the ground-truth timestamp");
      if (!paths.has_gt && std::abs(t_gt - c.stamp) <= opt.max_pose_gap) {
        c.T_world_cam = T;
        c.has_pose = true;
      }
    } else if (!paths.has_gt) {
      throw InputError(paths.gt,
                       "missing: associated.txt holds no poses ('t_rgb rgb t_depth "
                       "depth' lines), so groundtruth.txt is needed");
    }
    candidates.push_back(c);
  }
  return candidates;
}

// The colour images of rgb.txt, each with the depth image of depth.txt nearest in time (within
// max_depth_gap); counts the listed images and those without depth.
std::vector<Candidate> PairByStamp(const TumPaths& paths, const TumOptions& opt,
                                   TumRgbdDataset::IndexCounts* counts,
                                   std::string* first_no_depth) {
  const std::vector<TumListEntry> rgb = ReadTumFileList(paths.rgb);
  const std::vector<TumListEntry> depth = ReadTumFileList(paths.depth);
  const std::vector<int> match = MatchNearest(rgb, depth, opt.max_depth_gap);
  std::vector<Candidate> candidates;
  for (size_t i = 0; i < rgb.size(); ++i) {
    if (match[i] < 0) {
      if (counts->no_depth++ == 0) *first_no_depth = rgb[i].file;
      continue;
    }
    Candidate c;
    c.stamp = rgb[i].stamp;
    c.rgb = rgb[i].file;
    c.depth = depth[match[i]].file;
    candidates.push_back(c);
  }
  counts->listed = rgb.size();
  return candidates;
}

// Gives the candidates their poses, interpolated in the ground truth when there is one (else
// they keep those of associated.txt); returns how, for Describe().
std::string AttachPoses(const TumPaths& paths, const TumOptions& opt,
                        std::vector<Candidate>* candidates, std::string* first_no_pose) {
  if (paths.has_gt) {
    const std::vector<TumPoseSample> trajectory =
        ReadTumTrajectory(paths.gt, opt.quaternion_tolerance);
    if (trajectory.empty()) throw InputError(paths.gt, "holds no pose");
    for (Candidate& c : *candidates) {
      std::string why;
      c.has_pose = InterpolateTumPose(trajectory, c.stamp, opt.max_pose_gap, &c.T_world_cam, &why);
      if (!c.has_pose && first_no_pose->empty()) *first_no_pose = c.rgb + ": " + why;
    }
    return "poses interpolated in " + fs::path(paths.gt).filename().string() +
           " at the colour stamps (" + std::to_string(trajectory.size()) +
           " samples; nearest within " + Seconds(opt.max_pose_gap) + ")";
  }
  for (const Candidate& c : *candidates) {
    if (!c.has_pose && first_no_pose->empty()) {
      *first_no_pose = c.rgb + ": its ground-truth stamp is more than " +
                       Seconds(opt.max_pose_gap) + " from the colour stamp";
    }
  }
  return "poses of associated.txt as they are (no groundtruth.txt to interpolate in)";
}

}  // namespace

std::vector<TumListEntry> ReadTumFileList(const std::string& path) {
  std::vector<TumListEntry> entries;
  for (const TextLine& l : ReadDataLines(path, "TUM image list")) {
    const std::string source = At(path, l.number);
    if (l.tokens.size() != 2) {
      throw InputError(source, "expected 'timestamp filename', found '" + Joined(l.tokens) + "'");
    }
    entries.push_back({ParseNumberToken(source, l.tokens[0], "the timestamp"), l.tokens[1]});
  }
  return entries;
}

std::vector<TumPoseSample> ReadTumTrajectory(const std::string& path, double quaternion_tolerance) {
  std::vector<TumPoseSample> samples;
  for (const TextLine& l : ReadDataLines(path, "TUM ground truth")) {
    const std::string source = At(path, l.number);
    if (l.tokens.size() != 8) {
      throw InputError(source, "expected 'timestamp tx ty tz qx qy qz qw' (8 numbers), found " +
                                   std::to_string(l.tokens.size()) + " fields: '" +
                                   Joined(l.tokens) + "'");
    }
    TumPoseSample s;
    s.stamp = ParseNumberToken(source, l.tokens[0], "the timestamp");
    s.T_world_cam = PoseFromTokens(l.tokens, 1, source, quaternion_tolerance);
    samples.push_back(s);
  }
  std::stable_sort(
      samples.begin(), samples.end(),
      [](const TumPoseSample& a, const TumPoseSample& b) { return a.stamp < b.stamp; });
  return samples;
}

bool InterpolateTumPose(const std::vector<TumPoseSample>& trajectory, double stamp, double max_gap,
                        Eigen::Isometry3d* T_world_cam, std::string* why) {
  if (trajectory.empty()) {
    *why = "the ground truth is empty";
    return false;
  }
  const auto after = std::lower_bound(trajectory.begin(), trajectory.end(), stamp,
                                      [](const TumPoseSample& s, double t) { return s.stamp < t; });
  if (after == trajectory.end() || (after == trajectory.begin() && after->stamp > stamp)) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(4) << "stamp " << stamp
      << " lies outside the ground truth's time span " << trajectory.front().stamp << ".."
      << trajectory.back().stamp;
    *why = s.str();
    return false;
  }
  if (after->stamp == stamp) {
    *T_world_cam = after->T_world_cam;
    return true;
  }
  const TumPoseSample& a = *(after - 1);
  const TumPoseSample& b = *after;
  const double nearest = std::min(stamp - a.stamp, b.stamp - stamp);
  if (nearest > max_gap) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(4) << "stamp " << stamp
      << ": the nearest ground-truth sample is " << nearest << " s away (more than " << max_gap
      << " s: the motion capture lost the camera there)";
    *why = s.str();
    return false;
  }
  *T_world_cam =
      InterpolatePose(a.T_world_cam, b.T_world_cam, (stamp - a.stamp) / (b.stamp - a.stamp));
  return true;
}

int TumCameraNumber(const std::string& text) {
  std::string lower = text;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  static const std::regex re("(^|[^a-z0-9])(freiburg|fr)_?([123])(?![0-9])");
  std::set<int> found;
  for (std::sregex_iterator it(lower.begin(), lower.end(), re), end; it != end; ++it) {
    found.insert((*it)[3].str()[0] - '0');
  }
  return found.size() == 1 ? *found.begin() : 0;
}

Eigen::Vector4d TumColorIntrinsics(int camera_number) {
  switch (camera_number) {
    case 1:
      return {517.3, 516.5, 318.6, 255.3};
    case 2:
      return {520.9, 521.0, 325.1, 249.7};
    case 3:
      return {535.4, 539.2, 320.1, 247.6};
    default:
      throw InputError("TUM camera",
                       "there are freiburg1, 2 and 3, not " + std::to_string(camera_number));
  }
}

Eigen::Matrix<double, 5, 1> TumColorDistortion(int camera_number) {
  Eigen::Matrix<double, 5, 1> d;
  switch (camera_number) {
    case 1:
      d << 0.2624, -0.9531, -0.0054, 0.0026, 1.1633;
      return d;
    case 2:
      d << 0.2312, -0.7849, -0.0033, -0.0001, 0.9172;
      return d;
    case 3:
      return Eigen::Matrix<double, 5, 1>::Zero();
    default:
      throw InputError("TUM camera",
                       "there are freiburg1, 2 and 3, not " + std::to_string(camera_number));
  }
}

void MakeUndistortMaps(const PinholeCamera& camera, const Eigen::Matrix<double, 5, 1>& d,
                       cv::Mat* map_x, cv::Mat* map_y) {
  // For each pixel of the undistorted image, where the lens put it in the recorded one
  // (OpenCV's model: k1 k2 p1 p2 k3).
  *map_x = cv::Mat(camera.height(), camera.width(), CV_32FC1);
  *map_y = cv::Mat(camera.height(), camera.width(), CV_32FC1);
  for (int v = 0; v < camera.height(); ++v) {
    for (int u = 0; u < camera.width(); ++u) {
      const double x = (u - camera.cx()) / camera.fx(), y = (v - camera.cy()) / camera.fy();
      const double r2 = x * x + y * y;
      const double radial = 1 + d[0] * r2 + d[1] * r2 * r2 + d[4] * r2 * r2 * r2;
      const double xd = x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x);
      const double yd = y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y;
      map_x->at<float>(v, u) = static_cast<float>(camera.fx() * xd + camera.cx());
      map_y->at<float>(v, u) = static_cast<float>(camera.fy() * yd + camera.cy());
    }
  }
}

TumRgbdDataset::TumRgbdDataset(const std::string& dir, const DatasetConfig& config)
    : FrameSequenceDataset(dir, config, config.tum.depth_units_per_metre) {
  const TumOptions& opt = config_.tum;
  const fs::path root(dir);
  const TumPaths paths = FindTumFiles(dir, opt);
  TumIntrinsics intrinsics = ChooseIntrinsics(config_, dir, name_, paths);
  Eigen::Vector4d& k = intrinsics.k;
  // A negative focal length (ICL-NUIM's fy) mirrors the image axis. The project's cameras have
  // positive focal lengths: the camera's y axis and the world's are flipped together
  // (T' = S T S, S = diag(1, -1, 1)), which keeps T' a rotation and every projection the same.
  flip_y_ = k[1] < 0;
  if (flip_y_) {
    k[1] = -k[1];
    intrinsics.source += "; fy < 0: the camera's and the world's y axes are flipped";
  }
  if (k[0] < 0) {
    throw InputError(dir, "a negative fx (mirrored x axis) is not supported; give fx > 0");
  }
  const Eigen::Matrix<double, 5, 1> distortion = ChooseDistortion(config_, dir, name_, &intrinsics);
  intrinsics_source_ = intrinsics.source;

  // Frames with colour, depth and pose, in time order.
  std::vector<Candidate> candidates;
  std::string first_no_depth;
  if (paths.has_assoc) {
    pairing_ = "colour-depth pairs from " + fs::path(paths.assoc).filename().string();
    candidates = ReadAssociations(paths, opt);
    counts_.listed = candidates.size();
  } else {
    pairing_ = "colour-depth pairs matched by stamp within " + Seconds(opt.max_depth_gap);
    candidates = PairByStamp(paths, opt, &counts_, &first_no_depth);
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Candidate& a, const Candidate& b) { return a.stamp < b.stamp; });
  std::string first_no_pose;
  poses_ = AttachPoses(paths, opt, &candidates, &first_no_pose);

  std::string first_missing;
  for (const Candidate& c : candidates) {
    if (!c.has_pose) {
      ++counts_.no_pose;
      continue;
    }
    const int id = static_cast<int>(counts_.numbered++);
    if (!FrameSelected(id)) continue;
    ++counts_.in_range;
    Frame f;
    f.id = id;
    f.color_path = (root / c.rgb).string();
    f.depth_path = (root / c.depth).string();
    std::string problem = ImageFileProblem(f.color_path);
    if (problem.empty()) problem = ImageFileProblem(f.depth_path);
    if (!problem.empty()) {
      if (counts_.files_missing++ == 0) first_missing = problem;
      continue;
    }
    f.T_world_cam = c.T_world_cam;
    if (flip_y_) {
      const Eigen::Matrix3d S = Eigen::Vector3d(1, -1, 1).asDiagonal();
      f.T_world_cam.linear() = S * c.T_world_cam.linear() * S;
      f.T_world_cam.translation() = S * c.T_world_cam.translation();
    }
    frames_.push_back(std::move(f));
  }
  NoteSkips(first_no_depth, first_no_pose, first_missing);
  SetCameras(k, intrinsics.camera_number, distortion);
  SelectReferences();
}

void TumRgbdDataset::NoteSkips(const std::string& first_no_depth, const std::string& first_no_pose,
                               const std::string& first_missing) {
  const TumOptions& opt = config_.tum;
  auto note = [&](size_t n, size_t of, const std::string& what, const std::string& why,
                  const std::string& first) {
    if (n == 0) return;
    const std::string text =
        std::to_string(n) + " of " + std::to_string(of) + " " + what + ": " + why;
    notes_.push_back(text);
    Skip(name_ + ": skipped " + text + " (first: " + first + ")");
  };
  note(counts_.no_depth, counts_.listed, "listed colour images",
       "no depth image within " + Seconds(opt.max_depth_gap), first_no_depth);
  note(counts_.no_pose, counts_.no_pose + counts_.numbered, "colour-depth pairs",
       "no ground-truth pose at the colour stamp", first_no_pose);
  note(counts_.files_missing, counts_.in_range, "frames", "image files missing or empty",
       first_missing);
  if (frames_.empty()) {
    std::string reasons;
    for (const std::string& line : skipped()) reasons += ". " + line;
    throw InputError(dir_, "no usable frame in the frame range " + FrameRangeText() + " (" +
                               std::to_string(counts_.numbered) + " frames with depth and pose)" +
                               reasons);
  }
}

void TumRgbdDataset::SetCameras(const Eigen::Vector4d& k, int camera_number,
                                const Eigen::Matrix<double, 5, 1>& distortion) {
  // Image size from the first frame; Load() checks every other image against it.
  const cv::Mat first_color = cv::imread(frames_.front().color_path, cv::IMREAD_COLOR);
  if (first_color.empty()) throw InputError(frames_.front().color_path, "cannot decode image");
  if (camera_number != 0 && (first_color.cols != 640 || first_color.rows != 480)) {
    throw InputError(frames_.front().color_path,
                     "is " + std::to_string(first_color.cols) + "x" +
                         std::to_string(first_color.rows) +
                         ", but TUM's published intrinsics are for 640x480 images; pass " +
                         kIntrinsicsHint + " scaled to this size");
  }
  color_camera_ = PinholeCamera(k[0], k[1], k[2], k[3], first_color.cols, first_color.rows);
  depth_camera_ = color_camera_;  // registered: the depth images are in the colour camera
  reproject_ = false;
  if (config_.tum.undistort) {
    if (first_color.cols != 640 || first_color.rows != 480) {
      throw InputError(frames_.front().color_path,
                       "undistort: TUM's published distortion is for 640x480 images");
    }
    MakeUndistortMaps(color_camera_, distortion, &undistort_x_, &undistort_y_);
  }
}

std::string TumRgbdDataset::Describe() const {
  std::ostringstream s;
  s << "tum sequence " << name_ << " at " << dir_ << ": " << frames_.size()
    << " frame(s) used (numbers " << frames_.front().id << ".." << frames_.back().id << " of 0.."
    << counts_.numbered - 1 << ", stride " << config_.rgbd.frame_stride << ")"
    << DescribeSelection() << "; " << pairing_ << "; " << poses_ << "; colour camera "
    << color_camera_.ToString() << " (" << intrinsics_source_ << "); depth = value / "
    << depth_units_per_metre_ << " m, registered to the colour camera";
  if (!notes_.empty()) {
    s << "; skipped ";
    for (size_t i = 0; i < notes_.size(); ++i) s << (i ? ", " : "") << notes_[i];
  }
  if (skipped().size() > notes_.size()) {
    s << "; " << skipped().size() - notes_.size() << " reference(s) skipped";
  }
  return s.str();
}

}  // namespace adaptive_mvs
