#include "adaptive_mvs/fusion/depth_consistency.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <sstream>
#include <thread>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

// Positive, finite and below a million metres: larger values (3e38 from a broken depth file)
// are no depth and would put points where float distances overflow.
constexpr float kMaxDepth = 1e6f;
bool ValidDepth(float d) { return d > 0 && d < kMaxDepth; }

// Bilinear depth at (u, v) when all four neighbours are valid, else the nearest pixel's depth
// (0 if that is invalid): interpolating across a depth edge would invent a surface.
float SampleDepth(const cv::Mat& depth, double u, double v) {
  const int x0 = static_cast<int>(std::floor(u)), y0 = static_cast<int>(std::floor(v));
  const int x1 = std::min(x0 + 1, depth.cols - 1), y1 = std::min(y0 + 1, depth.rows - 1);
  const float ax = static_cast<float>(u - x0), ay = static_cast<float>(v - y0);
  const float* r0 = depth.ptr<float>(y0);
  const float* r1 = depth.ptr<float>(y1);
  const float d00 = r0[x0], d01 = r0[x1], d10 = r1[x0], d11 = r1[x1];
  if (ValidDepth(d00) && ValidDepth(d01) && ValidDepth(d10) && ValidDepth(d11)) {
    return (1 - ay) * ((1 - ax) * d00 + ax * d01) + ay * ((1 - ax) * d10 + ax * d11);
  }
  const int xn = std::clamp(static_cast<int>(std::lround(u)), 0, depth.cols - 1);
  const int yn = std::clamp(static_cast<int>(std::lround(v)), 0, depth.rows - 1);
  const float d = depth.at<float>(yn, xn);
  return ValidDepth(d) ? d : 0.f;
}

struct NeighbourGeometry {
  const DepthView* view;
  Eigen::Matrix3d R_src_ref;
  Eigen::Vector3d t_src_ref;
  Eigen::Matrix3d R_ref_src;
  Eigen::Vector3d t_ref_src;
};

// The relative poses of the neighbours to the reference, after checking each neighbour.
std::vector<NeighbourGeometry> NeighbourGeometries(
    const DepthView& ref, const std::vector<const DepthView*>& neighbours) {
  std::vector<NeighbourGeometry> geo;
  for (const DepthView* n : neighbours) {
    n->Check("neighbour view " + std::to_string(n->id));
    const Eigen::Isometry3d T_src_ref = n->T_world_cam.inverse() * ref.T_world_cam;
    const Eigen::Isometry3d T_ref_src = T_src_ref.inverse();
    geo.push_back({n, T_src_ref.linear(), T_src_ref.translation(), T_ref_src.linear(),
                   T_ref_src.translation()});
  }
  return geo;
}

// How many neighbours agree with the reference's depth d at pixel (u, v), its point p_ref: the
// neighbour's depth there, projected back, lands within max_reprojection_px of (u, v) at a
// depth within max_relative_depth of d. Adds the depths of the agreeing ones to *sum.
int CountAgreeing(const Eigen::Vector3d& p_ref, int u, int v, float d,
                  const std::vector<NeighbourGeometry>& geo, const PinholeCamera& K,
                  const ConsistencyConfig& config, double* sum) {
  const double max_err2 = config.max_reprojection_px * config.max_reprojection_px;
  int agree = 0;
  for (const NeighbourGeometry& g : geo) {
    const Eigen::Vector3d p_src = g.R_src_ref * p_ref + g.t_src_ref;
    if (p_src.z() <= 1e-12) continue;
    const PinholeCamera& Ks = g.view->camera;
    const Eigen::Vector2d uv_src = Ks.Project(p_src);
    if (!Ks.Contains(uv_src.x(), uv_src.y())) continue;
    const float ds = SampleDepth(g.view->depth, uv_src.x(), uv_src.y());
    if (ds <= 0) continue;
    const Eigen::Vector3d q_ref =
        g.R_ref_src * Ks.Backproject(uv_src.x(), uv_src.y(), ds) + g.t_ref_src;
    if (q_ref.z() <= 1e-12) continue;
    const Eigen::Vector2d uv_back = K.Project(q_ref);
    const double du = uv_back.x() - u, dv = uv_back.y() - v;
    if (du * du + dv * dv >= max_err2) continue;
    if (std::abs(q_ref.z() - d) >= config.max_relative_depth * d) continue;
    *sum += q_ref.z();
    ++agree;
  }
  return agree;
}

// Runs rows(r0, r1) over bands of the H rows, on num_threads threads (0 = all cores; at
// least 8 rows a band).
void ForEachRowBand(int num_threads, int H, const std::function<void(int, int)>& rows) {
  int threads =
      num_threads > 0 ? num_threads : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, std::max(1, H / 8));
  if (threads == 1) {
    rows(0, H);
  } else {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) {
      pool.emplace_back(rows, H * t / threads, H * (t + 1) / threads);
    }
    for (auto& th : pool) th.join();
  }
}

}  // namespace

void DepthView::Check(const std::string& source) const {
  if (depth.empty() || depth.type() != CV_32FC1) {
    throw InputError(source, "depth map must be a non-empty single-channel float image");
  }
  const std::string size = std::to_string(depth.cols) + "x" + std::to_string(depth.rows);
  if (!confidence.empty() && (confidence.type() != CV_32FC1 || confidence.size() != depth.size())) {
    throw InputError(source, "confidence map is " + std::to_string(confidence.cols) + "x" +
                                 std::to_string(confidence.rows) +
                                 " (or not float), the depth map " + size +
                                 "; they must have the same size");
  }
  if (!colors.empty() && (colors.type() != CV_8UC3 || colors.size() != depth.size())) {
    throw InputError(source, "colour image at depth resolution must be 8-bit RGB of size " + size);
  }
  if (camera.width() != depth.cols || camera.height() != depth.rows) {
    throw InputError(source, "camera is for " + std::to_string(camera.width()) + "x" +
                                 std::to_string(camera.height()) + " pixels, the depth map is " +
                                 size + " (scale the intrinsics to the depth map)");
  }
}

const std::vector<ConfigField<ConsistencyConfig>>& ConsistencyConfigFields() {
  static const std::vector<ConfigField<ConsistencyConfig>> fields = [] {
    using C = ConsistencyConfig;
    return std::vector<ConfigField<C>>{
        MakeConfigField("max_reprojection_px", "reprojection error at most (reference pixels)",
                        &C::max_reprojection_px),
        MakeConfigField("max_relative_depth", "relative depth difference at most",
                        &C::max_relative_depth),
        MakeConfigField("min_consistent_views", "agreeing neighbours needed (0 = no test)",
                        &C::min_consistent_views),
        MakeConfigField("min_confidence", "keep pixels with confidence above this",
                        &C::min_confidence),
        MakeConfigField("num_threads", "threads (0 = all cores)", &C::num_threads),
    };
  }();
  return fields;
}

void ConsistencyConfig::Validate(const ConfigFieldNamer& names) const {
  const ConfigFieldNamer name = ConfigFieldNamer(names).Add(ConsistencyConfigFields(), *this);
  RequireField(max_reprojection_px > 0 && std::isfinite(max_reprojection_px),
               name(max_reprojection_px),
               "must be > 0 pixels (the reprojection threshold), got " +
                   std::to_string(max_reprojection_px));
  RequireField(
      max_relative_depth > 0 && std::isfinite(max_relative_depth), name(max_relative_depth),
      "must be > 0 (the relative depth threshold), got " + std::to_string(max_relative_depth));
  RequireField(min_consistent_views >= 0, name(min_consistent_views),
               "must be >= 0 agreeing views, got " + std::to_string(min_consistent_views));
  RequireField(
      min_confidence >= 0 && min_confidence <= 1, name(min_confidence),
      "must be in [0, 1] (the confidence threshold), got " + std::to_string(min_confidence));
  RequireField(num_threads >= 0, name(num_threads), "must be >= 0 (0 = all cores)");
}

ConsistencyResult CheckConsistency(const DepthView& ref,
                                   const std::vector<const DepthView*>& neighbours,
                                   const ConsistencyConfig& config) {
  config.Validate();
  ref.Check("reference view " + std::to_string(ref.id));
  const std::vector<NeighbourGeometry> geo = NeighbourGeometries(ref, neighbours);
  const int H = ref.depth.rows, W = ref.depth.cols;
  ConsistencyResult result;
  result.fused_depth = cv::Mat::zeros(H, W, CV_32FC1);
  result.num_consistent = cv::Mat::zeros(H, W, CV_32SC1);
  const PinholeCamera& K = ref.camera;
  std::atomic<long long> valid{0}, confident{0}, kept{0};

  auto rows = [&](int r0, int r1) {
    long long n_valid = 0, n_confident = 0, n_kept = 0;
    for (int v = r0; v < r1; ++v) {
      const float* drow = ref.depth.ptr<float>(v);
      const float* crow = ref.confidence.empty() ? nullptr : ref.confidence.ptr<float>(v);
      float* out = result.fused_depth.ptr<float>(v);
      int32_t* count_row = result.num_consistent.ptr<int32_t>(v);
      for (int u = 0; u < W; ++u) {
        const float d = drow[u];
        if (!ValidDepth(d)) continue;
        ++n_valid;
        const float c = crow ? crow[u] : 1.f;
        if (!(c > config.min_confidence)) continue;
        ++n_confident;
        const Eigen::Vector3d p_ref = K.Backproject(u, v, d);
        double sum = d;
        const int agree = CountAgreeing(p_ref, u, v, d, geo, K, config, &sum);
        count_row[u] = agree;
        if (agree >= config.min_consistent_views) {
          out[u] = static_cast<float>(sum / (agree + 1));
          ++n_kept;
        }
      }
    }
    valid += n_valid;
    confident += n_confident;
    kept += n_kept;
  };

  ForEachRowBand(config.num_threads, H, rows);
  result.valid_pixels = valid;
  result.confident_pixels = confident;
  result.kept_pixels = kept;
  return result;
}

CameraScaling ParseCameraScaling(const std::string& text, const std::string& option) {
  if (text == "auto") return CameraScaling::kAuto;
  if (text == "stride") return CameraScaling::kStride;
  if (text == "resize") return CameraScaling::kResize;
  throw InputError(option, "unknown camera scaling '" + text + "'; use auto, stride or resize");
}

PinholeCamera CameraForDepthMap(const PinholeCamera& image_camera, int depth_width,
                                int depth_height, CameraScaling scaling,
                                const std::string& source) {
  const int W = image_camera.width(), H = image_camera.height();
  std::ostringstream sizes;
  sizes << "image " << W << "x" << H << ", depth map " << depth_width << "x" << depth_height;
  if (depth_width <= 0 || depth_height <= 0 || depth_width > W || depth_height > H) {
    throw InputError(source, "depth map larger than its image (" + sizes.str() +
                                 "); cams/ must describe the image the depth was computed from");
  }
  if (depth_width == W && depth_height == H) return image_camera;
  const bool integer =
      W % depth_width == 0 && H % depth_height == 0 && W / depth_width == H / depth_height;
  if (scaling == CameraScaling::kStride || (scaling == CameraScaling::kAuto && integer)) {
    if (!integer) {
      throw InputError(source,
                       "stride camera scaling needs image size = k x depth size for one "
                       "integer k (" +
                           sizes.str() + "); use --cam-scaling resize");
    }
    return image_camera.ScaledForStride(W / depth_width);
  }
  return image_camera.Resized(depth_width, depth_height);
}

void AppendFusedPoints(const DepthView& view, const ConsistencyResult& result, PointCloud* cloud) {
  const int H = view.depth.rows, W = view.depth.cols;
  const Eigen::Matrix3d R = view.T_world_cam.linear();
  const Eigen::Vector3d t = view.T_world_cam.translation();
  PointCloud part;
  part.Reserve(static_cast<size_t>(result.kept_pixels));
  for (int v = 0; v < H; ++v) {
    const float* f = result.fused_depth.ptr<float>(v);
    for (int u = 0; u < W; ++u) {
      if (!ValidDepth(f[u])) continue;
      const Eigen::Vector3d p = R * view.camera.Backproject(u, v, f[u]) + t;
      part.points.push_back(p.cast<float>());
      if (!view.colors.empty()) {
        const cv::Vec3b c = view.colors.at<cv::Vec3b>(v, u);
        part.colors.push_back({c[0], c[1], c[2]});
      }
      part.confidence.push_back(view.confidence.empty() ? 1.f : view.confidence.at<float>(v, u));
      part.num_views.push_back(result.num_consistent.at<int32_t>(v, u));
    }
  }
  if (cloud->empty()) {
    *cloud = std::move(part);
  } else {
    cloud->Append(part);
  }
}

}  // namespace adaptive_mvs
