#include "adaptive_mvs/data/rgbd_sequence_dataset.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <sstream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"

namespace adaptive_mvs {
namespace fs = std::filesystem;
namespace {

std::vector<double> ReadNumbers(const std::string& path, size_t expected, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open " + what + " (missing or unreadable)");
  std::vector<std::string> tokens;
  std::string t;
  while (in >> t) tokens.push_back(t);
  if (tokens.empty()) throw InputError(path, what + " is empty");
  if (tokens.size() < expected) {
    throw InputError(path, "truncated " + what + ": " + std::to_string(tokens.size()) +
                               " numbers, expected " + std::to_string(expected));
  }
  if (tokens.size() > expected) {
    throw InputError(path, what + " has " + std::to_string(tokens.size()) + " numbers, expected " +
                               std::to_string(expected));
  }
  std::vector<double> values;
  for (size_t i = 0; i < tokens.size(); ++i) {
    values.push_back(
        ParseNumberToken(path, tokens[i], what + " (entry " + std::to_string(i + 1) + ")"));
  }
  return values;
}

}  // namespace

Eigen::Matrix4d ReadMatrix4File(const std::string& path) {
  const auto v = ReadNumbers(path, 16, "4x4 pose matrix");
  Eigen::Matrix4d M;
  for (int i = 0; i < 16; ++i) M(i / 4, i % 4) = v[i];
  return M;
}

Eigen::Matrix3d ReadMatrix3File(const std::string& path) {
  const auto v = ReadNumbers(path, 9, "3x3 intrinsic matrix");
  Eigen::Matrix3d M;
  for (int i = 0; i < 9; ++i) M(i / 3, i % 3) = v[i];
  return M;
}

RgbdSequenceDataset::RgbdSequenceDataset(const std::string& dir, const DatasetConfig& config)
    : FrameSequenceDataset(dir, config, config.rgbd.depth_units_per_metre) {
  std::error_code ec;
  const std::string intrinsics_path = (fs::path(dir) / "camera-intrinsics.txt").string();
  if (!fs::is_regular_file(intrinsics_path, ec)) {
    throw InputError(intrinsics_path,
                     "missing: an RGB-D sequence folder needs camera-intrinsics.txt (3x3 K of the "
                     "depth camera) beside its frame-NNNNNN.{color.jpg,depth.png,pose.txt} files");
  }
  const Eigen::Matrix3d K_depth = ReadMatrix3File(intrinsics_path);
  AddFrames(dir, ListFrames(dir));
  SetCameras(dir, K_depth, intrinsics_path);
  SelectReferences();
}

std::vector<std::pair<int, std::string>> RgbdSequenceDataset::ListFrames(
    const std::string& dir) const {
  std::error_code ec;
  const std::regex pose_re(R"(frame-(\d+)\.pose\.txt)");
  std::vector<std::pair<int, std::string>> ids;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    std::smatch m;
    if (!std::regex_match(name, m, pose_re)) continue;
    if (m[1].length() > 9) {
      throw InputError((fs::path(dir) / name).string(),
                       "frame number " + m[1].str() +
                           " has more than 9 digits; 7-Scenes frames are "
                           "numbered frame-000000 to frame-999999999");
    }
    const int id = std::stoi(m[1].str());
    if (!FrameSelected(id)) continue;
    ids.emplace_back(id, m[1].str());
  }
  std::sort(ids.begin(), ids.end());
  if (ids.empty()) {
    throw InputError(dir, "no frame-NNNNNN.pose.txt in the frame range " + FrameRangeText());
  }
  return ids;
}

void RgbdSequenceDataset::AddFrames(const std::string& dir,
                                    const std::vector<std::pair<int, std::string>>& ids) {
  std::error_code ec;
  for (const auto& [id, digits] : ids) {
    Frame f;
    f.id = id;
    const fs::path base = fs::path(dir) / ("frame-" + digits);
    const std::string pose_path = base.string() + ".pose.txt";
    f.depth_path = base.string() + ".depth.png";
    f.color_path = base.string() + ".color.png";
    if (!fs::exists(f.color_path, ec)) f.color_path = base.string() + ".color.jpg";
    const std::string label = name_ + "/frame " + std::to_string(id);
    if (const std::string p = ImageFileProblem(f.color_path); !p.empty()) {
      Skip(label + ": colour image " + p + " (frame not used)");
      continue;
    }
    try {
      f.T_world_cam = PoseFromMatrix(ReadMatrix4File(pose_path), pose_path);
    } catch (const InputError& e) {
      Skip(label + ": " + e.what() + " (frame not used)");
      continue;
    }
    frames_.push_back(std::move(f));
  }
  if (frames_.empty()) {
    throw InputError(dir, "no usable frame (" + std::to_string(skipped().size()) +
                              " skipped). First problem: " + skipped().front());
  }
}

void RgbdSequenceDataset::SetCameras(const std::string& dir, const Eigen::Matrix3d& K_depth,
                                     const std::string& intrinsics_path) {
  const RgbdOptions& opt = config_.rgbd;
  std::error_code ec;
  // Image sizes from the first frame; Load() checks every other image against them.
  const cv::Mat first_color = cv::imread(frames_.front().color_path, cv::IMREAD_COLOR);
  if (first_color.empty()) throw InputError(frames_.front().color_path, "cannot decode image");
  int depth_w = first_color.cols, depth_h = first_color.rows;
  for (const Frame& f : frames_) {
    if (fs::is_regular_file(f.depth_path, ec)) {
      const cv::Mat d = ReadDepthPng16(f.depth_path, opt.depth_units_per_metre);
      depth_w = d.cols;
      depth_h = d.rows;
      break;
    }
  }
  depth_camera_ = PinholeCamera::FromK(K_depth, depth_w, depth_h, intrinsics_path);
  if (opt.has_color_intrinsics() && opt.color_fy < 0) {
    throw InputError(dir,
                     "colour intrinsics with fy < 0 (a mirrored y axis) are read only for "
                     "TUM-format sequences; give fy > 0");
  }
  if (opt.has_color_intrinsics()) {
    color_camera_ = PinholeCamera(opt.color_fx, opt.color_fy, opt.color_cx, opt.color_cy,
                                  first_color.cols, first_color.rows);
    reproject_ = true;
  } else {
    if (depth_w != first_color.cols || depth_h != first_color.rows) {
      throw InputError(dir, "colour images are " + std::to_string(first_color.cols) + "x" +
                                std::to_string(first_color.rows) + " but depth images " +
                                std::to_string(depth_w) + "x" + std::to_string(depth_h) +
                                ": give the colour camera's intrinsics");
    }
    color_camera_ =
        PinholeCamera::FromK(K_depth, first_color.cols, first_color.rows, intrinsics_path);
  }
}

std::string RgbdSequenceDataset::Describe() const {
  std::ostringstream s;
  s << "rgbd sequence " << name_ << " at " << dir_ << ": " << frames_.size()
    << " frame(s) used (numbers " << frames_.front().id << ".." << frames_.back().id << ", stride "
    << config_.rgbd.frame_stride << ")" << DescribeSelection() << "; depth camera "
    << depth_camera_.ToString();
  if (reproject_) {
    s << "; colour camera " << color_camera_.ToString() << " (GT depth re-projected into it)";
  } else {
    s << "; colour camera = depth camera";
  }
  if (!skipped().empty()) s << "; " << skipped().size() << " skipped";
  return s.str();
}

}  // namespace adaptive_mvs
