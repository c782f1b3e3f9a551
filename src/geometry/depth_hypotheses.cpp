#include "adaptive_mvs/geometry/depth_hypotheses.h"

#include <cmath>
#include <sstream>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

std::vector<double> SampleDepthHypotheses(double depth_min, double depth_max, int num,
                                          DepthSampling sampling) {
  const bool inverse = sampling == DepthSampling::kUniformInverseDepth;
  if (num < 2 || !std::isfinite(depth_min) || !std::isfinite(depth_max) || depth_max <= depth_min ||
      depth_min < 0 || (inverse && depth_min <= 0)) {
    std::ostringstream s;
    s << "invalid depth range [" << depth_min << ", " << depth_max << "] with " << num
      << " hypotheses: need " << (inverse ? "0 < " : "0 <= ")
      << "depth_min < depth_max and at least 2 hypotheses";
    throw InputError("", s.str());
  }
  std::vector<double> depths(num);
  for (int i = 0; i < num; ++i) {
    const double t = static_cast<double>(i) / (num - 1);
    if (inverse) {
      const double inv = (1 - t) / depth_min + t / depth_max;
      depths[i] = 1.0 / inv;
    } else {
      depths[i] = depth_min + t * (depth_max - depth_min);
    }
  }
  depths.front() = depth_min;
  depths.back() = depth_max;
  return depths;
}

std::vector<double> MvsnetDepthHypotheses(double depth_min, double interval, int num) {
  if (num < 1 || !(interval > 0) || !std::isfinite(depth_min)) {
    std::ostringstream s;
    s << "invalid MVSNet depth sampling DEPTH_MIN=" << depth_min << " DEPTH_INTERVAL=" << interval
      << " D=" << num << " (interval and D must be positive)";
    throw InputError("", s.str());
  }
  std::vector<double> depths(num);
  for (int i = 0; i < num; ++i) depths[i] = depth_min + i * interval;
  return depths;
}

DepthSampling ParseDepthSampling(const std::string& name) {
  if (name == "depth" || name == "uniform_depth") return DepthSampling::kUniformDepth;
  if (name == "inverse_depth" || name == "uniform_inverse_depth") {
    return DepthSampling::kUniformInverseDepth;
  }
  throw InputError("", "unknown depth sampling '" + name + "' (use 'depth' or 'inverse_depth')");
}

std::string ToString(DepthSampling sampling) {
  return sampling == DepthSampling::kUniformDepth ? "depth" : "inverse_depth";
}

}  // namespace adaptive_mvs
