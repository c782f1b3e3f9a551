#include "adaptive_mvs/data/frame_sequence_dataset.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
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

// Degrees between the rays from the reference's scene point (scene_depth along its optical
// axis) to the two camera centres.
double ParallaxDegrees(const Eigen::Isometry3d& T_world_ref, const Eigen::Isometry3d& T_world_src,
                       double scene_depth) {
  const Eigen::Vector3d point = T_world_ref * Eigen::Vector3d(0, 0, scene_depth);
  const Eigen::Vector3d a = T_world_ref.translation() - point;
  const Eigen::Vector3d b = T_world_src.translation() - point;
  const double cosine = a.dot(b) / std::max(1e-12, a.norm() * b.norm());
  return std::acos(std::clamp(cosine, -1.0, 1.0)) * 180.0 / M_PI;
}

}  // namespace

void InvalidateDepthEdges(cv::Mat& depth, double threshold) {
  CV_Assert(depth.type() == CV_32FC1);
  if (!(threshold > 0)) return;
  cv::Mat edge(depth.size(), CV_8UC1, cv::Scalar(0));
  auto jump = [threshold](float a, float b) {
    return a > 0 && b > 0 && std::abs(a - b) > threshold * std::min(a, b);
  };
  for (int r = 0; r < depth.rows; ++r) {
    const float* d = depth.ptr<float>(r);
    const float* below = r + 1 < depth.rows ? depth.ptr<float>(r + 1) : nullptr;
    for (int c = 0; c < depth.cols; ++c) {
      if (c + 1 < depth.cols && jump(d[c], d[c + 1])) {
        edge.at<uint8_t>(r, c) = edge.at<uint8_t>(r, c + 1) = 1;
      }
      if (below && jump(d[c], below[c])) edge.at<uint8_t>(r, c) = edge.at<uint8_t>(r + 1, c) = 1;
    }
  }
  // The pixels next to an edge pixel too: a mixed pixel lies on either side of the jump.
  for (int r = 0; r < depth.rows; ++r) {
    float* d = depth.ptr<float>(r);
    for (int c = 0; c < depth.cols; ++c) {
      bool near_edge = false;
      for (int dr = -1; dr <= 1 && !near_edge; ++dr) {
        for (int dc = -1; dc <= 1 && !near_edge; ++dc) {
          const int rr = r + dr, cc = c + dc;
          near_edge =
              rr >= 0 && rr < depth.rows && cc >= 0 && cc < depth.cols && edge.at<uint8_t>(rr, cc);
        }
      }
      if (near_edge) d[c] = 0;
    }
  }
}

std::string ImageFileProblem(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return path + " is missing";
  if (fs::file_size(path, ec) == 0) return path + " is empty (0 bytes)";
  return "";
}

cv::Mat ReadDepthPng16(const std::string& path, double units_per_metre) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw InputError(path, "depth image is missing");
  const cv::Mat raw = cv::imread(path, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
  if (raw.empty()) throw InputError(path, "cannot decode depth image (corrupt or not a PNG)");
  if (raw.depth() != CV_16U || raw.channels() != 1) {
    throw InputError(path, "depth image must be 16-bit single channel, found " +
                               std::to_string(raw.elemSize1() * 8) + "-bit");
  }
  cv::Mat depth(raw.size(), CV_32FC1);
  const float scale = static_cast<float>(1.0 / units_per_metre);
  for (int r = 0; r < raw.rows; ++r) {
    const uint16_t* s = raw.ptr<uint16_t>(r);
    float* d = depth.ptr<float>(r);
    for (int c = 0; c < raw.cols; ++c) {
      d[c] = (s[c] == 0 || s[c] == 65535) ? 0.f : s[c] * scale;
    }
  }
  return depth;
}

cv::Mat ReprojectDepth(const cv::Mat& depth, const PinholeCamera& from, const PinholeCamera& to,
                       const Eigen::Isometry3d& T_to_from) {
  CV_Assert(depth.type() == CV_32FC1);
  cv::Mat out(to.height(), to.width(), CV_32FC1, cv::Scalar(0));
  const double sx0 = to.fx() / from.fx(), sy0 = to.fy() / from.fy();
  for (int v = 0; v < depth.rows; ++v) {
    const float* d = depth.ptr<float>(v);
    for (int u = 0; u < depth.cols; ++u) {
      const double z = d[u];
      if (!(z > 0) || !std::isfinite(z)) continue;
      const Eigen::Vector3d q = T_to_from * from.Backproject(u, v, z);
      if (q.z() <= 1e-9) continue;
      const Eigen::Vector2d uv = to.Project(q);
      // Footprint of the source pixel in the target: neighbouring footprints abut, so the
      // covered region has no holes whatever the focal length ratio.
      const double hx = 0.5 * sx0 * z / q.z(), hy = 0.5 * sy0 * z / q.z();
      const int c0 = std::max(0, static_cast<int>(std::ceil(uv.x() - hx)));
      const int c1 = std::min(to.width() - 1, static_cast<int>(std::ceil(uv.x() + hx)) - 1);
      const int r0 = std::max(0, static_cast<int>(std::ceil(uv.y() - hy)));
      const int r1 = std::min(to.height() - 1, static_cast<int>(std::ceil(uv.y() + hy)) - 1);
      const float zq = static_cast<float>(q.z());
      for (int r = r0; r <= r1; ++r) {
        float* o = out.ptr<float>(r);
        for (int c = c0; c <= c1; ++c) {
          if (o[c] == 0 || zq < o[c]) o[c] = zq;
        }
      }
    }
  }
  return out;
}

FrameSequenceDataset::FrameSequenceDataset(const std::string& dir, const DatasetConfig& config,
                                           double depth_units_per_metre)
    : dir_(dir), config_(config), depth_units_per_metre_(depth_units_per_metre) {
  config_.Validate();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(dir, "RGB-D sequence folder does not exist");
  fs::path normal = fs::absolute(dir).lexically_normal();
  if (normal.filename().empty()) normal = normal.parent_path();
  name_ = normal.filename().string();
}

bool FrameSequenceDataset::FrameSelected(int id) const {
  const RgbdOptions& opt = config_.rgbd;
  if (id < opt.first_frame || (opt.last_frame >= 0 && id > opt.last_frame)) return false;
  return (id - opt.first_frame) % opt.frame_stride == 0;
}

std::string FrameSequenceDataset::FrameRangeText() const {
  const RgbdOptions& opt = config_.rgbd;
  return std::to_string(opt.first_frame) + ".." +
         (opt.last_frame < 0 ? "end" : std::to_string(opt.last_frame));
}

void FrameSequenceDataset::SelectReferences() {
  const RgbdOptions& opt = config_.rgbd;
  const bool need_depth = !(opt.scene_depth > 0) || !config_.has_depth_range();
  for (size_t r = 0; r < frames_.size(); r += opt.reference_stride) {
    const Frame& ref = frames_[r];
    const std::string label = name_ + "/ref " + std::to_string(ref.id);
    Sample sample;
    double scene_depth = opt.scene_depth;
    sample.depth_min = config_.depth_min;
    sample.depth_max = config_.depth_max;
    if (need_depth) {
      cv::Mat depth;
      try {
        depth = ReadDepthPng16(ref.depth_path, depth_units_per_metre_);
      } catch (const InputError& e) {
        Skip(label + ": " + e.what() + " (needed for the automatic depth range; set one)");
        continue;
      }
      double lo = 0, hi = 0, med_lo = 0, med_hi = 0;
      if (!RobustDepthRange(depth, config_.depth_percentile_low, config_.depth_percentile_high,
                            config_.depth_margin, &lo, &hi) ||
          !RobustDepthRange(depth, 0.5, 0.5, 0.0, &med_lo, &med_hi)) {
        Skip(label + ": too few valid depths in " + ref.depth_path +
             " for an automatic depth range (set depth_min/depth_max and scene_depth)");
        continue;
      }
      if (!(scene_depth > 0)) scene_depth = med_lo;
      if (!config_.has_depth_range()) {
        sample.depth_min = lo;
        sample.depth_max = hi;
      }
    }
    std::vector<double> scores(frames_.size(), 0.0);
    for (size_t s = 0; s < frames_.size(); ++s) {
      const int gap = std::abs(frames_[s].id - ref.id);
      if (s == r || gap < opt.min_frame_gap || gap > opt.max_frame_gap) continue;
      if (Baseline(ref.T_world_cam, frames_[s].T_world_cam) < kMinBaselineFraction * scene_depth) {
        continue;
      }
      if (opt.min_parallax_deg > 0 || opt.max_parallax_deg > 0) {
        const double angle = ParallaxDegrees(ref.T_world_cam, frames_[s].T_world_cam, scene_depth);
        if (angle < opt.min_parallax_deg ||
            (opt.max_parallax_deg > 0 && angle > opt.max_parallax_deg)) {
          continue;
        }
      }
      scores[s] = PoseScore(color_camera_, ref.T_world_cam, color_camera_, frames_[s].T_world_cam,
                            scene_depth, config_.view_selection);
    }
    sample.frames = PickViewsOrSkip(
        scores, static_cast<int>(r), config_.num_sources, label,
        "neighbour(s) with a positive view score within " + std::to_string(opt.min_frame_gap) +
            ".." + std::to_string(opt.max_frame_gap) + " frames" + ParallaxText(),
        " (raise max_frame_gap?)");
    if (sample.frames.empty()) continue;
    samples_.push_back(std::move(sample));
  }
  RequireSamples(samples_.size(), dir_, "reference");
}

std::string FrameSequenceDataset::DescribeSelection() const {
  const RgbdOptions& opt = config_.rgbd;
  std::ostringstream s;
  s << ", " << samples_.size() << " reference(s) (every " << opt.reference_stride << "), "
    << config_.num_sources << " source(s) within " << opt.min_frame_gap << ".." << opt.max_frame_gap
    << " frames" << ParallaxText();
  if (opt.depth_edge_threshold > 0) {
    s << "; ground truth masked at depth jumps over " << opt.depth_edge_threshold * 100 << "%";
  }
  if (!undistort_x_.empty()) s << "; images undistorted";
  if (config_.has_depth_range()) {
    s << "; depth range " << config_.depth_min << ".." << config_.depth_max;
  } else {
    s << "; depth range from GT percentiles " << config_.depth_percentile_low << ".."
      << config_.depth_percentile_high << " +-" << config_.depth_margin * 100 << "%";
  }
  s << " (" << ToString(config_.depth_sampling) << ")";
  return s.str();
}

std::string FrameSequenceDataset::ParallaxText() const {
  const RgbdOptions& opt = config_.rgbd;
  if (!(opt.min_parallax_deg > 0 || opt.max_parallax_deg > 0)) return "";
  std::ostringstream s;
  s << " at a parallax of " << opt.min_parallax_deg << "..";
  if (opt.max_parallax_deg > 0) {
    s << opt.max_parallax_deg;
  } else {
    s << "any";
  }
  s << " degrees";
  return s.str();
}

std::vector<int> FrameSequenceDataset::frame_ids() const {
  std::vector<int> ids;
  for (const auto& f : frames_) ids.push_back(f.id);
  return ids;
}

std::string FrameSequenceDataset::SampleName(size_t i) const {
  CheckIndex(i);
  return name_ + "/ref " + std::to_string(frames_[samples_[i].frames[0]].id);
}

cv::Mat FrameSequenceDataset::LoadDepthAtColor(const Frame& frame) const {
  const cv::Mat depth = ReadDepthPng16(frame.depth_path, depth_units_per_metre_);
  if (depth.cols != depth_camera_.width() || depth.rows != depth_camera_.height()) {
    throw InputError(frame.depth_path, "depth image size differs from the sequence's " +
                                           std::to_string(depth_camera_.width()) + "x" +
                                           std::to_string(depth_camera_.height()));
  }
  cv::Mat at_color = reproject_ ? ReprojectDepth(depth, depth_camera_, color_camera_) : depth;
  if (!undistort_x_.empty()) {
    cv::Mat undistorted;
    // Nearest: interpolating depth across an edge invents surfaces that are not there.
    cv::remap(at_color, undistorted, undistort_x_, undistort_y_, cv::INTER_NEAREST,
              cv::BORDER_CONSTANT, cv::Scalar(0));
    at_color = undistorted;
  }
  InvalidateDepthEdges(at_color, config_.rgbd.depth_edge_threshold);
  return at_color;
}

MultiViewSample FrameSequenceDataset::Load(size_t i) const {
  CheckIndex(i);
  const Sample& s = samples_[i];
  MultiViewSample out;
  out.scene = name_;
  out.name = SampleName(i);
  for (int f : s.frames) {
    const Frame& frame = frames_[f];
    out.views.push_back(
        LoadView(frame.id, frame.color_path, frame.T_world_cam, [&](int width, int height) {
          if (width != color_camera_.width() || height != color_camera_.height()) {
            throw InputError(frame.color_path, "image is " + std::to_string(width) + "x" +
                                                   std::to_string(height) +
                                                   " but the sequence's colour camera is " +
                                                   color_camera_.ToString());
          }
          return color_camera_;
        }));
    if (!undistort_x_.empty()) {
      cv::Mat undistorted;
      cv::remap(out.views.back().image, undistorted, undistort_x_, undistort_y_, cv::INTER_LINEAR,
                cv::BORDER_REPLICATE);
      out.views.back().image = undistorted;
    }
  }
  SetSampleDepths(config_, s.depth_min, s.depth_max, &out);
  if (config_.load_depth_gt) {
    const Frame& ref = frames_[s.frames[0]];
    std::error_code ec;
    if (fs::is_regular_file(ref.depth_path, ec)) {
      cv::Mat depth = LoadDepthAtColor(ref);
      out.mask_gt = MakeDepthMask(depth);
      out.depth_gt = depth;
    }
  }
  return out;
}

}  // namespace adaptive_mvs
