#include "adaptive_mvs/geometry/pinhole_camera.h"

#include <gtest/gtest.h>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

TEST(PinholeCameraTest, ProjectInvertsBackproject) {
  const PinholeCamera cam(500, 510, 319.5, 239.5, 640, 480);
  const Eigen::Vector3d p = cam.Backproject(100.25, 400.75, 2.5);
  EXPECT_DOUBLE_EQ(p.z(), 2.5);
  const Eigen::Vector2d uv = cam.Project(p);
  EXPECT_NEAR(uv.x(), 100.25, 1e-12);
  EXPECT_NEAR(uv.y(), 400.75, 1e-12);
}

TEST(PinholeCameraTest, KAndInverse) {
  const PinholeCamera cam(500, 510, 320, 240, 640, 480);
  EXPECT_TRUE((cam.K() * cam.Kinv()).isIdentity(1e-12));
  const PinholeCamera same = PinholeCamera::FromK(cam.K(), 640, 480);
  EXPECT_DOUBLE_EQ(same.fy(), 510);
  EXPECT_DOUBLE_EQ(same.cy(), 240);
}

TEST(PinholeCameraTest, ResizedKeepsPixelCentresConsistent) {
  // After resizing an image by s, the point seen at pixel centre u is seen at (u+0.5)s-0.5.
  const PinholeCamera cam(500, 500, 320, 240, 640, 480);
  const PinholeCamera half = cam.Resized(320, 240);
  EXPECT_EQ(half.width(), 320);
  EXPECT_EQ(half.height(), 240);
  const Eigen::Vector3d p(0.3, -0.2, 3.0);
  const Eigen::Vector2d a = cam.Project(p), b = half.Project(p);
  EXPECT_NEAR(b.x(), (a.x() + 0.5) * 0.5 - 0.5, 1e-9);
  EXPECT_NEAR(b.y(), (a.y() + 0.5) * 0.5 - 0.5, 1e-9);
}

TEST(PinholeCameraTest, ScaledForStrideDividesK) {
  const PinholeCamera cam(400, 400, 320, 256, 640, 512);
  const PinholeCamera f = cam.ScaledForStride(4);
  EXPECT_EQ(f.width(), 160);
  EXPECT_EQ(f.height(), 128);
  EXPECT_DOUBLE_EQ(f.fx(), 100);
  EXPECT_DOUBLE_EQ(f.cx(), 80);
}

TEST(PinholeCameraTest, CroppedShiftsPrincipalPoint) {
  const PinholeCamera cam(500, 500, 320, 240, 640, 480);
  const PinholeCamera c = cam.Cropped(32, 16, 576, 448);
  const Eigen::Vector3d p(0.1, 0.2, 2.0);
  EXPECT_NEAR(c.Project(p).x(), cam.Project(p).x() - 32, 1e-9);
  EXPECT_NEAR(c.Project(p).y(), cam.Project(p).y() - 16, 1e-9);
  EXPECT_THROW(cam.Cropped(100, 0, 600, 480), InputError);
}

TEST(PinholeCameraTest, RejectsInvalidIntrinsics) {
  EXPECT_THROW(PinholeCamera(0, 500, 320, 240, 640, 480), InputError);
  EXPECT_THROW(PinholeCamera(500, 500, 320, 240, 0, 480), InputError);
  Eigen::Matrix3d K = PinholeCamera(500, 500, 320, 240, 640, 480).K();
  K(0, 1) = 3;
  try {
    PinholeCamera::FromK(K, 640, 480, "cams/00000001_cam.txt");
    FAIL() << "skew accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cams/00000001_cam.txt"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("skew"), std::string::npos);
  }
  K(0, 1) = 0;
  K(2, 2) = 2;
  EXPECT_THROW(PinholeCamera::FromK(K, 640, 480), InputError);
}

}  // namespace
}  // namespace adaptive_mvs
