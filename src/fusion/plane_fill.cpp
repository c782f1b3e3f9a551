#include "adaptive_mvs/fusion/plane_fill.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"

namespace adaptive_mvs {
namespace {

bool IsPoint(float d) { return d > 0 && std::isfinite(d); }

// Three points fit a plane exactly; a fit that can be wrong needs more.
constexpr size_t kMinPoints = 6;

struct Tile {
  int x0, y0, w, h;
};

struct Point {
  double u, v, z;
};

// The tile's points, in coordinates centred on the tile.
std::vector<Point> TilePoints(const cv::Mat& depth, const Tile& t) {
  std::vector<Point> p;
  const double uc = t.x0 + 0.5 * (t.w - 1), vc = t.y0 + 0.5 * (t.h - 1);
  for (int y = t.y0; y < t.y0 + t.h; ++y) {
    const float* row = depth.ptr<float>(y);
    for (int x = t.x0; x < t.x0 + t.w; ++x) {
      if (IsPoint(row[x])) p.push_back({x - uc, y - vc, row[x]});
    }
  }
  return p;
}

// The points' spread in the direction where it is least (the smaller eigenvalue of their
// covariance, in coordinates scaled by the tile's sides): points along one line, of any
// direction, have none there and do not fix a plane.
bool SpreadOverBothAxes(const std::vector<Point>& p, const Tile& t, double min_spread) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const Point& q : p) mean += Eigen::Vector2d(q.u / t.w, q.v / t.h);
  mean /= static_cast<double>(p.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const Point& q : p) {
    const Eigen::Vector2d d = Eigen::Vector2d(q.u / t.w, q.v / t.h) - mean;
    cov += d * d.transpose();
  }
  cov /= static_cast<double>(p.size());
  const double least = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov).eigenvalues()[0];
  return std::sqrt(std::max(least, 0.0)) >= min_spread;
}

// Least squares of the inverse depth, a u + b v + c; false when it is not determined.
bool FitInverseDepthPlane(const std::vector<Point>& p, Eigen::Vector3d* abc) {
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const Point& q : p) {
    const Eigen::Vector3d x(q.u, q.v, 1.0);
    A += x * x.transpose();
    b += x / q.z;
  }
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(A);
  if (ldlt.info() != Eigen::Success || !(ldlt.rcond() > 1e-9)) return false;
  *abc = ldlt.solve(b);
  return abc->allFinite();
}

double PlaneDepth(const Eigen::Vector3d& abc, double u, double v) {
  const double rho = abc[0] * u + abc[1] * v + abc[2];
  return rho > 0 ? 1.0 / rho : 0.0;
}

class Filler {
 public:
  Filler(const cv::Mat& depth, const PlaneFillConfig& c) : in_(depth), c_(c) {
    out_.depth = depth.clone();
    out_.filled = cv::Mat::zeros(depth.size(), CV_8UC1);
  }

  PlaneFillResult Run() {
    const int s = std::max(c_.max_tile, 1);
    for (int y = 0; y < in_.rows; y += s) {
      for (int x = 0; x < in_.cols; x += s) {
        Visit({x, y, std::min(s, in_.cols - x), std::min(s, in_.rows - y)}, s);
      }
    }
    return std::move(out_);
  }

 private:
  // Fills the tile from its plane, or splits it into four (down to min_tile).
  void Visit(const Tile& t, int side) {
    const std::vector<Point> p = TilePoints(in_, t);
    const size_t area = static_cast<size_t>(t.w) * t.h;
    if (p.size() == area) return;  // nothing to fill
    if (TryFill(t, p)) return;
    const int half = side / 2;
    if (half < c_.min_tile || half < 1) return;
    for (int dy = 0; dy < t.h; dy += half) {
      for (int dx = 0; dx < t.w; dx += half) {
        Visit({t.x0 + dx, t.y0 + dy, std::min(half, t.w - dx), std::min(half, t.h - dy)}, half);
      }
    }
  }

  bool TryFill(const Tile& t, const std::vector<Point>& p) {
    // A sliver at the map's border, narrower than min_tile, is not fitted: a few points fit
    // any plane there.
    if (t.w < c_.min_tile || t.h < c_.min_tile) return false;
    const double area = static_cast<double>(t.w) * t.h;
    if (p.size() < kMinPoints || static_cast<double>(p.size()) < c_.min_share * area) {
      return false;
    }
    if (!SpreadOverBothAxes(p, t, c_.min_spread)) return false;
    Eigen::Vector3d abc;
    if (!FitInverseDepthPlane(p, &abc)) return false;
    double z_min = p[0].z, z_max = p[0].z;
    for (const Point& q : p) {
      const double z = PlaneDepth(abc, q.u, q.v);
      if (!(z > 0) || std::fabs(z - q.z) > c_.max_residual * q.z) return false;
      z_min = std::min(z_min, q.z);
      z_max = std::max(z_max, q.z);
    }
    // Within the tile the plane stays near its points' depths; a plane seen nearly edge-on
    // whose depth runs off (towards its horizon) is not filled in.
    const double uc = t.x0 + 0.5 * (t.w - 1), vc = t.y0 + 0.5 * (t.h - 1);
    for (int y = t.y0; y < t.y0 + t.h; ++y) {
      float* row = out_.depth.ptr<float>(y);
      uint8_t* mark = out_.filled.ptr<uint8_t>(y);
      for (int x = t.x0; x < t.x0 + t.w; ++x) {
        if (IsPoint(row[x])) continue;
        const double z = PlaneDepth(abc, x - uc, y - vc);
        if (!(z >= 0.5 * z_min && z <= 2.0 * z_max)) continue;
        row[x] = static_cast<float>(z);
        mark[x] = 255;
        ++out_.filled_pixels;
      }
    }
    ++out_.planes;
    return true;
  }

  const cv::Mat& in_;
  const PlaneFillConfig& c_;
  PlaneFillResult out_;
};

}  // namespace

void PlaneFillConfig::Validate() const {
  RequireField(min_tile >= 2, "min_tile", "must be >= 2 depth pixels");
  RequireField(max_tile >= min_tile, "max_tile", "must be >= min_tile");
  RequireField(std::isfinite(min_share) && min_share > 0 && min_share < 1, "min_share",
               "must be in (0, 1)");
  RequireField(std::isfinite(max_residual) && max_residual > 0 && max_residual < 1, "max_residual",
               "must be in (0, 1) (0.02 = 2 %)");
  RequireField(std::isfinite(min_spread) && min_spread >= 0 && min_spread < 0.5, "min_spread",
               "must be in [0, 0.5)");
}

PlaneFillResult FillPlanes(const cv::Mat& depth, const PlaneFillConfig& config) {
  config.Validate();
  if (depth.empty()) return {cv::Mat(), cv::Mat(), 0, 0};
  RequireField(depth.type() == CV_32FC1, "depth", "must be a CV_32FC1 depth map");
  return Filler(depth, config).Run();
}

}  // namespace adaptive_mvs
