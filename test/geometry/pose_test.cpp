#include "adaptive_mvs/geometry/pose.h"

#include <gtest/gtest.h>

#include <cmath>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

Eigen::Isometry3d MakePose(double angle, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  T.translation() = t;
  return T;
}

TEST(PoseTest, RelativePoseComposes) {
  const Eigen::Isometry3d T_world_a = MakePose(0.3, {0, 1, 0}, {1, 2, 3});
  const Eigen::Isometry3d T_world_b = MakePose(-0.5, {1, 1, 0}, {-1, 0, 2});
  const Eigen::Isometry3d T_a_b = RelativePose(T_world_a, T_world_b);
  EXPECT_TRUE((T_world_a * T_a_b).isApprox(T_world_b, 1e-12));
  EXPECT_NEAR(Baseline(T_world_a, T_world_b), std::sqrt(4 + 4 + 1), 1e-12);
}

TEST(PoseTest, AnglesOfRotations) {
  EXPECT_NEAR(RotationAngle(MakePose(0.7, {0, 0, 1}, {0, 0, 0})), 0.7, 1e-9);
  const Eigen::Isometry3d a = MakePose(0.0, {0, 1, 0}, {0, 0, 0});
  const Eigen::Isometry3d b = MakePose(0.4, {0, 1, 0}, {5, 0, 0});
  EXPECT_NEAR(ViewingAngle(a, b), 0.4, 1e-9);
}

TEST(PoseTest, LookAtPointsOpticalAxisAtTargetWithUpUp) {
  const Eigen::Vector3d eye(1, 2, 1.5), target(3, 5, 0.5), up(0, 0, 1);
  const Eigen::Isometry3d T = LookAt(eye, target, up);
  EXPECT_TRUE(OpticalAxis(T).isApprox((target - eye).normalized(), 1e-12));
  EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-12);
  // The image's y axis (down) has a negative component along world up.
  EXPECT_LT(T.linear().col(1).dot(up), 0);
  // The camera's x axis (right) is horizontal.
  EXPECT_NEAR(T.linear().col(0).dot(up), 0, 1e-12);
  EXPECT_THROW(LookAt(eye, eye, up), InputError);
  EXPECT_THROW(LookAt(eye, eye + up, up), InputError);
}

TEST(PoseTest, InterpolatePoseEndsAndMiddle) {
  const Eigen::Isometry3d a = MakePose(0.0, {0, 0, 1}, {0, 0, 0});
  const Eigen::Isometry3d b = MakePose(1.0, {0, 0, 1}, {2, 0, 0});
  EXPECT_TRUE(InterpolatePose(a, b, 0).isApprox(a, 1e-12));
  EXPECT_TRUE(InterpolatePose(a, b, 1).isApprox(b, 1e-12));
  const Eigen::Isometry3d m = InterpolatePose(a, b, 0.5);
  EXPECT_NEAR(RotationAngle(m), 0.5, 1e-9);
  EXPECT_TRUE(m.translation().isApprox(Eigen::Vector3d(1, 0, 0), 1e-12));
}

TEST(PoseTest, PoseFromMatrixValidates) {
  const Eigen::Isometry3d T = MakePose(0.2, {1, 2, 3}, {0.5, -1, 2});
  EXPECT_TRUE(PoseFromMatrix(T.matrix()).isApprox(T, 1e-12));
  Eigen::Matrix4d M = T.matrix();
  M(3, 0) = 1;
  EXPECT_THROW(PoseFromMatrix(M, "frame-000001.pose.txt"), InputError);
  M = T.matrix();
  M.topLeftCorner<3, 3>() *= 2.0;
  try {
    PoseFromMatrix(M, "frame-000001.pose.txt");
    FAIL() << "scaled rotation accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("frame-000001.pose.txt"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("orthonormal"), std::string::npos);
  }
  M = T.matrix();
  M.col(0) *= -1.0;
  EXPECT_THROW(PoseFromMatrix(M), InputError);
  M = T.matrix();
  M(0, 3) = std::nan("");
  EXPECT_THROW(PoseFromMatrix(M), InputError);
  // Rounded matrices from text files are accepted and re-orthonormalised.
  M = T.matrix();
  M(0, 0) += 2e-4;
  const Eigen::Isometry3d fixed = PoseFromMatrix(M);
  EXPECT_TRUE((fixed.linear().transpose() * fixed.linear()).isIdentity(1e-12));
}

}  // namespace
}  // namespace adaptive_mvs
