#include "adaptive_mvs/pipeline/keyframe_selector.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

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
    const bool time_went_back = frame.stamp < last_stamp_;
    if (!time_went_back && frame.stamp - last_stamp_ < config_.min_interval) return false;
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
  last_stamp_ = frame.stamp;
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
