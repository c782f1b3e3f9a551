#include "adaptive_mvs/geometry/pose.h"

#include <Eigen/SVD>
#include <cmath>
#include <sstream>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

Eigen::Isometry3d PoseFromMatrix(const Eigen::Matrix4d& M, const std::string& source,
                                 double tolerance) {
  if (!M.allFinite()) throw InputError(source, "pose matrix contains NaN or Inf");
  if (std::abs(M(3, 0)) > 1e-9 || std::abs(M(3, 1)) > 1e-9 || std::abs(M(3, 2)) > 1e-9 ||
      std::abs(M(3, 3) - 1.0) > 1e-9) {
    throw InputError(source, "pose matrix bottom row is not [0 0 0 1]");
  }
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  const double orth_err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orth_err > tolerance) {
    std::ostringstream s;
    s << "rotation part is not orthonormal (max |R^T R - I| = " << orth_err
      << "); is this a projection matrix or a scaled pose?";
    throw InputError(source, s.str());
  }
  if (R.determinant() < 0) {
    throw InputError(source, "rotation part has determinant -1 (a reflection, not a rotation)");
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = svd.matrixU() * svd.matrixV().transpose();
  T.translation() = M.topRightCorner<3, 1>();
  return T;
}

Eigen::Isometry3d RelativePose(const Eigen::Isometry3d& T_world_a,
                               const Eigen::Isometry3d& T_world_b) {
  return T_world_a.inverse() * T_world_b;
}

Eigen::Vector3d CameraCenter(const Eigen::Isometry3d& T_world_cam) {
  return T_world_cam.translation();
}

Eigen::Vector3d OpticalAxis(const Eigen::Isometry3d& T_world_cam) {
  return T_world_cam.linear().col(2);
}

double Baseline(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

double RotationAngle(const Eigen::Isometry3d& T) {
  const double c = std::clamp((T.linear().trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}

double ViewingAngle(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const double c = std::clamp(OpticalAxis(a).dot(OpticalAxis(b)), -1.0, 1.0);
  return std::acos(c);
}

Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                         const Eigen::Vector3d& up) {
  const Eigen::Vector3d forward = target - eye;
  if (forward.norm() < 1e-12) throw InputError("", "LookAt: eye and target coincide");
  const Eigen::Vector3d z = forward.normalized();
  Eigen::Vector3d x = z.cross(up);  // image right = forward x up
  if (x.norm() < 1e-9) throw InputError("", "LookAt: up direction is parallel to the view");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

Eigen::Isometry3d InterpolatePose(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b,
                                  double t) {
  const Eigen::Quaterniond qa(a.linear()), qb(b.linear());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = qa.slerp(t, qb).normalized().toRotationMatrix();
  T.translation() = (1 - t) * a.translation() + t * b.translation();
  return T;
}

}  // namespace adaptive_mvs
