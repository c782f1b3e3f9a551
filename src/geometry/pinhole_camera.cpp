#include "adaptive_mvs/geometry/pinhole_camera.h"

#include <cmath>
#include <sstream>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

PinholeCamera::PinholeCamera(double fx, double fy, double cx, double cy, int width, int height)
    : fx_(fx), fy_(fy), cx_(cx), cy_(cy), width_(width), height_(height) {
  if (!(fx > 0) || !(fy > 0) || !std::isfinite(fx) || !std::isfinite(fy) || !std::isfinite(cx) ||
      !std::isfinite(cy)) {
    std::ostringstream s;
    s << "invalid intrinsics fx=" << fx << " fy=" << fy << " cx=" << cx << " cy=" << cy
      << " (focal lengths must be positive and finite)";
    throw InputError("", s.str());
  }
  if (width <= 0 || height <= 0) {
    throw InputError("",
                     "invalid image size " + std::to_string(width) + "x" + std::to_string(height));
  }
}

PinholeCamera PinholeCamera::FromK(const Eigen::Matrix3d& K, int width, int height,
                                   const std::string& source) {
  const double scale = std::max(std::abs(K(0, 0)), 1.0);
  if (std::abs(K(1, 0)) > 1e-9 * scale || std::abs(K(2, 0)) > 1e-9 || std::abs(K(2, 1)) > 1e-9 ||
      std::abs(K(2, 2) - 1.0) > 1e-6) {
    throw InputError(source, "intrinsic matrix is not of the form [fx s cx; 0 fy cy; 0 0 1]");
  }
  if (std::abs(K(0, 1)) > 1e-6 * scale) {
    throw InputError(source, "intrinsic matrix has non-zero skew " + std::to_string(K(0, 1)) +
                                 "; only zero-skew pinhole cameras are supported");
  }
  try {
    return PinholeCamera(K(0, 0), K(1, 1), K(0, 2), K(1, 2), width, height);
  } catch (const InputError& e) {
    throw InputError(source, e.what());
  }
}

Eigen::Matrix3d PinholeCamera::K() const {
  Eigen::Matrix3d K;
  K << fx_, 0, cx_, 0, fy_, cy_, 0, 0, 1;
  return K;
}

Eigen::Matrix3d PinholeCamera::Kinv() const {
  Eigen::Matrix3d Ki;
  Ki << 1 / fx_, 0, -cx_ / fx_, 0, 1 / fy_, -cy_ / fy_, 0, 0, 1;
  return Ki;
}

PinholeCamera PinholeCamera::Resized(int new_width, int new_height) const {
  const double sx = static_cast<double>(new_width) / width_;
  const double sy = static_cast<double>(new_height) / height_;
  return PinholeCamera(fx_ * sx, fy_ * sy, (cx_ + 0.5) * sx - 0.5, (cy_ + 0.5) * sy - 0.5,
                       new_width, new_height);
}

PinholeCamera PinholeCamera::ScaledForStride(int stride) const {
  if (stride <= 0) throw InputError("", "stride must be positive");
  const double s = 1.0 / stride;
  return PinholeCamera(fx_ * s, fy_ * s, cx_ * s, cy_ * s, width_ / stride, height_ / stride);
}

PinholeCamera PinholeCamera::Cropped(int x0, int y0, int crop_width, int crop_height) const {
  if (x0 < 0 || y0 < 0 || crop_width <= 0 || crop_height <= 0 || x0 + crop_width > width_ ||
      y0 + crop_height > height_) {
    std::ostringstream s;
    s << "crop (" << x0 << "," << y0 << ") " << crop_width << "x" << crop_height
      << " does not fit in a " << width_ << "x" << height_ << " image";
    throw InputError("", s.str());
  }
  return PinholeCamera(fx_, fy_, cx_ - x0, cy_ - y0, crop_width, crop_height);
}

Eigen::Vector2d PinholeCamera::Project(const Eigen::Vector3d& p) const {
  return {fx_ * p.x() / p.z() + cx_, fy_ * p.y() / p.z() + cy_};
}

Eigen::Vector3d PinholeCamera::Backproject(double u, double v, double depth) const {
  return {(u - cx_) / fx_ * depth, (v - cy_) / fy_ * depth, depth};
}

bool PinholeCamera::Contains(double u, double v) const {
  return u >= 0 && v >= 0 && u <= width_ - 1 && v <= height_ - 1;
}

std::string PinholeCamera::ToString() const {
  std::ostringstream s;
  s << width_ << "x" << height_ << " fx=" << fx_ << " fy=" << fy_ << " cx=" << cx_ << " cy=" << cy_;
  return s.str();
}

}  // namespace adaptive_mvs
