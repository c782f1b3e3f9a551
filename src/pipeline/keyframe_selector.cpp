#include "adaptive_mvs/pipeline/keyframe_selector.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

const std::vector<ConfigField<KeyframeSelectorConfig>>& KeyframeSelectorConfigFields() {
  static const std::vector<ConfigField<KeyframeSelectorConfig>> fields = [] {
    using K = KeyframeSelectorConfig;
    std::vector<ConfigField<KeyframeSelectorConfig>> f;
    f.push_back(MakeConfigField("keyframe_min_translation",
                                "new keyframe after this much motion (m)", &K::min_translation));
    f.push_back(MakeConfigField("keyframe_min_rotation_deg", "... or this much rotation (degrees)",
                                &K::min_rotation_deg));
    f.push_back(MakeConfigField("keyframe_min_interval", "seconds between keyframes at least",
                                &K::min_interval));
    f.push_back(MakeConfigField("pose_jump_max_speed",
                                "faster pose changes between frames are a jump: a new segment "
                                "(m/s, 0 = off)",
                                &K::pose_jump_max_speed));
    f.push_back(MakeConfigField("pose_jump_max_angular_speed",
                                "... or faster turns (deg/s, 0 = off)",
                                &K::pose_jump_max_angular_speed));
    f.push_back(MakeConfigField("map_reset_on_jump", "clear the map at a pose jump",
                                &K::map_reset_on_jump));
    return f;
  }();
  return fields;
}

const std::vector<ConfigField<WindowConfig>>& WindowConfigFields() {
  static const std::vector<ConfigField<WindowConfig>> fields = [] {
    using W = WindowConfig;
    std::vector<ConfigField<WindowConfig>> f;
    f.push_back(MakeConfigField("inference_neighbours",
                                "N neighbours per inference window (paper: 4)",
                                &W::inference_neighbours));
    f.push_back(MakeConfigField("adaptation_neighbours",
                                "N neighbours per adaptation window (paper: 2)",
                                &W::adaptation_neighbours));
    f.push_back(MakeConfigField("min_baseline", "neighbours closer than this are skipped (m)",
                                &W::min_baseline));
    f.push_back(MakeConfigField("max_baseline", "neighbours further than this are skipped (m)",
                                &W::max_baseline));
    f.push_back(MakeConfigField(
        "scene_depth", "depth for the overlap score before any prediction (m)", &W::scene_depth));
    f.push_back(MakeConfigField("max_keyframes", "keyframes kept as neighbour candidates",
                                &W::max_keyframes));
    f.push_back(MakeConfigField("min_parallax_deg",
                                "windows triangulating the scene under this angle "
                                "publish no depth (degrees, 0 = off)",
                                &W::min_parallax_deg));
    return f;
  }();
  return fields;
}

void KeyframeSelectorConfig::Validate() const {
  const ConfigFieldNamer name(KeyframeSelectorConfigFields(), *this);
  RequireField(std::isfinite(min_translation) && min_translation >= 0, name(min_translation),
               "must be >= 0 metres");
  RequireField(std::isfinite(min_rotation_deg) && min_rotation_deg >= 0, name(min_rotation_deg),
               "must be >= 0 degrees");
  RequireField(std::isfinite(min_interval) && min_interval >= 0, name(min_interval),
               "must be >= 0 seconds");
  RequireField(std::isfinite(pose_jump_max_speed) && pose_jump_max_speed >= 0,
               name(pose_jump_max_speed), "must be >= 0 m/s (0 = off)");
  RequireField(std::isfinite(pose_jump_max_angular_speed) && pose_jump_max_angular_speed >= 0,
               name(pose_jump_max_angular_speed), "must be >= 0 deg/s (0 = off)");
}

void WindowConfig::Validate() const {
  const ConfigFieldNamer name(WindowConfigFields(), *this);
  RequireField(inference_neighbours >= 1 && inference_neighbours <= 16, name(inference_neighbours),
               "must be 1..16 (the paper uses 4 at test time)");
  RequireField(adaptation_neighbours >= 1 && adaptation_neighbours <= 16,
               name(adaptation_neighbours), "must be 1..16 (the paper uses 2 for training)");
  RequireField(std::isfinite(min_baseline) && min_baseline >= 0, name(min_baseline),
               "must be >= 0 metres");
  RequireField(std::isfinite(max_baseline) && max_baseline > min_baseline, name(max_baseline),
               "must be > min_baseline");
  RequireField(std::isfinite(scene_depth) && scene_depth > 0, name(scene_depth),
               "must be > 0 metres");
  RequireField(max_keyframes >= 2, name(max_keyframes),
               "must be >= 2 (a reference and a neighbour)");
  RequireField(max_keyframes > std::max(inference_neighbours, adaptation_neighbours),
               name(max_keyframes), "must exceed the number of neighbours of a window");
  RequireField(std::isfinite(min_parallax_deg) && min_parallax_deg >= 0 && min_parallax_deg < 90,
               name(min_parallax_deg), "must be in [0, 90) degrees (0 = off)");
}

void Frame::Check(const std::string& source) const {
  if (image.empty() || image.type() != CV_32FC3) {
    throw InputError(source, "the image must be CV_32FC3 RGB in [0, 1] (got " +
                                 (image.empty() ? std::string("an empty image")
                                                : "OpenCV type " + std::to_string(image.type())) +
                                 ")");
  }
  if (camera.width() != image.cols || camera.height() != image.rows) {
    throw InputError(source, "the camera is " + std::to_string(camera.width()) + "x" +
                                 std::to_string(camera.height()) + " but the image is " +
                                 std::to_string(image.cols) + "x" + std::to_string(image.rows));
  }
  if (!(camera.fx() > 0) || !(camera.fy() > 0)) {
    throw InputError(source, "the camera's focal lengths must be > 0 (is camera_info filled?)");
  }
  const Eigen::Matrix4d& m = T_world_cam.matrix();
  if (!m.allFinite()) throw InputError(source, "the camera pose is not finite");
  const Eigen::Matrix3d R = T_world_cam.linear();
  if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-3 ||
      std::fabs(R.determinant() - 1) > 1e-3) {
    throw InputError(source, "the camera pose's rotation is not a rotation (orthonormal, det 1)");
  }
  if (!depth_gt.empty() && (depth_gt.type() != CV_32FC1 || depth_gt.size() != image.size())) {
    throw InputError(source, "the ground-truth depth must be CV_32FC1 of the image's size");
  }
}

KeyframeSelector::KeyframeSelector(Config config) : config_(config) { config_.Validate(); }

bool KeyframeSelector::Accept(const Frame& frame) {
  if (has_last_) {
    // A stamp before the last keyframe's means time went back (a bag started over or loops):
    // the interval counts again from there; the motion rule still applies.
    const bool time_went_back = frame.stamp_ns < last_stamp_;
    if (!time_went_back && StampSeconds(frame.stamp_ns - last_stamp_) < config_.min_interval) {
      return false;
    }
    const Eigen::Isometry3d delta = last_T_world_cam_.inverse() * frame.T_world_cam;
    const double translation = delta.translation().norm();
    const double rotation_deg =
        Eigen::AngleAxisd(delta.linear()).angle() * 180.0 / 3.14159265358979323846;
    if (translation < config_.min_translation && rotation_deg < config_.min_rotation_deg) {
      return false;
    }
  }
  has_last_ = true;
  last_T_world_cam_ = frame.T_world_cam;
  last_stamp_ = frame.stamp_ns;
  return true;
}

std::vector<std::pair<int, double>> SelectNeighbours(const PosedView& reference,
                                                     const std::vector<PosedView>& candidates,
                                                     int n, double scene_depth,
                                                     const WindowConfig& config) {
  std::vector<double> scores(candidates.size(), 0.0);
  const Eigen::Vector3d c_ref = reference.T_world_cam.translation();
  for (size_t i = 0; i < candidates.size(); ++i) {
    const double baseline = (candidates[i].T_world_cam.translation() - c_ref).norm();
    if (baseline < config.min_baseline || baseline > config.max_baseline) continue;
    scores[i] = PoseScore(reference.camera, reference.T_world_cam, candidates[i].camera,
                          candidates[i].T_world_cam, scene_depth, config.view_selection);
  }
  return SelectTopViews(scores, n);
}

}  // namespace adaptive_mvs
