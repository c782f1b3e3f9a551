// Depth hypotheses (the planes of the plane sweep).
#pragma once

#include <string>
#include <vector>

namespace adaptive_mvs {

enum class DepthSampling {
  kUniformDepth,         // equal steps in depth (MVSNet on DTU)
  kUniformInverseDepth,  // equal steps in 1/depth: fine near, coarse far (robots, outdoors)
};

// `num` depths from depth_min to depth_max inclusive, increasing. Throws InputError unless
// 0 < depth_min < depth_max (depth_min may be 0 for uniform depth) and num >= 2.
std::vector<double> SampleDepthHypotheses(double depth_min, double depth_max, int num,
                                          DepthSampling sampling);

// MVSNet convention: depth_min + i * interval, i in [0, num).
std::vector<double> MvsnetDepthHypotheses(double depth_min, double interval, int num);

// "depth" / "uniform_depth" or "inverse_depth" / "uniform_inverse_depth".
DepthSampling ParseDepthSampling(const std::string& name);
std::string ToString(DepthSampling sampling);

}  // namespace adaptive_mvs
