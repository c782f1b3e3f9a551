// Pinhole camera intrinsics with the image size they belong to.
// Convention: pixel (u, v) = (column, row), the centre of the top-left pixel is (0, 0).
#pragma once

#include <Eigen/Core>
#include <string>

namespace adaptive_mvs {

class PinholeCamera {
 public:
  PinholeCamera() = default;
  // Throws InputError if the focal lengths or the size are not positive.
  PinholeCamera(double fx, double fy, double cx, double cy, int width, int height);
  // K must be upper triangular with K(2,2) == 1 and zero skew; `source` names the file it came
  // from for the error message.
  static PinholeCamera FromK(const Eigen::Matrix3d& K, int width, int height,
                             const std::string& source = "");

  double fx() const { return fx_; }
  double fy() const { return fy_; }
  double cx() const { return cx_; }
  double cy() const { return cy_; }
  int width() const { return width_; }
  int height() const { return height_; }
  Eigen::Matrix3d K() const;
  Eigen::Matrix3d Kinv() const;

  // Intrinsics after resampling the image to new_width x new_height (cv::resize): pixel
  // centres map as u' = (u + 0.5) * s - 0.5.
  PinholeCamera Resized(int new_width, int new_height) const;
  // Intrinsics of a feature map computed with total stride `stride` from this image (a
  // strided convolution with "same" padding puts feature j on input pixel stride * j).
  // Size is width / stride (integer division).
  PinholeCamera ScaledForStride(int stride) const;
  // Intrinsics of the crop whose top-left pixel is (x0, y0) in this image.
  // Throws InputError if the crop does not lie inside the image.
  PinholeCamera Cropped(int x0, int y0, int crop_width, int crop_height) const;

  // Camera coordinates (z forward) -> pixel. Undefined for z <= 0.
  Eigen::Vector2d Project(const Eigen::Vector3d& p_cam) const;
  // Pixel + z-depth -> camera coordinates.
  Eigen::Vector3d Backproject(double u, double v, double depth) const;
  // Whether (u, v) lies within the pixel-centre extent [0, w-1] x [0, h-1].
  bool Contains(double u, double v) const;

  std::string ToString() const;

 private:
  double fx_ = 1, fy_ = 1, cx_ = 0, cy_ = 0;
  int width_ = 1, height_ = 1;
};

}  // namespace adaptive_mvs
