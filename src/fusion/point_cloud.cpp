#include "adaptive_mvs/fusion/point_cloud.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

constexpr Rgb8 kNeutralColor{128, 128, 128};

template <typename T>
void AppendAttribute(std::vector<T>& dst, size_t dst_points, const std::vector<T>& src,
                     size_t src_points, const T& neutral) {
  if (dst.empty() && src.empty()) return;
  if (dst.empty()) dst.assign(dst_points, neutral);
  if (src.empty()) {
    dst.insert(dst.end(), src_points, neutral);
  } else {
    dst.insert(dst.end(), src.begin(), src.end());
  }
}

template <typename T>
void CheckLength(const std::vector<T>& v, size_t n, const char* name, const std::string& source) {
  if (!v.empty() && v.size() != n) {
    throw InputError(source, std::string(name) + " has " + std::to_string(v.size()) +
                                 " entries for " + std::to_string(n) + " points");
  }
}

}  // namespace

void PointCloud::Reserve(size_t n) {
  points.reserve(n);
  colors.reserve(n);
  confidence.reserve(n);
  num_views.reserve(n);
}

void PointCloud::Clear() {
  points.clear();
  colors.clear();
  confidence.clear();
  num_views.clear();
}

void PointCloud::Append(const PointCloud& other) {
  const size_t n = points.size(), m = other.points.size();
  AppendAttribute(colors, n, other.colors, m, kNeutralColor);
  AppendAttribute(confidence, n, other.confidence, m, 1.0f);
  AppendAttribute(num_views, n, other.num_views, m, 0);
  points.insert(points.end(), other.points.begin(), other.points.end());
}

void PointCloud::CheckConsistent(const std::string& source) const {
  CheckLength(colors, points.size(), "colors", source);
  CheckLength(confidence, points.size(), "confidence", source);
  CheckLength(num_views, points.size(), "num_views", source);
}

std::vector<size_t> ThinToMinSpacing(const std::vector<Eigen::Vector3f>& points,
                                     double min_spacing) {
  std::vector<size_t> kept;
  if (!(min_spacing > 0)) {
    kept.resize(points.size());
    for (size_t i = 0; i < points.size(); ++i) kept[i] = i;
    return kept;
  }
  // Cells of side min_spacing: any kept point within min_spacing lies in the 27 cells around.
  // Per cell a linked list of kept points (head in the hash map, links in `next`), which keeps
  // allocations to one per cell. Coordinates beyond the 21-bit key range are clamped: close
  // points still share or neighbour a cell, so the result stays exact (just slower there).
  constexpr int64_t kOffset = int64_t{1} << 20;
  auto cell = [&](double c) {
    return std::clamp<int64_t>(static_cast<int64_t>(std::floor(c)), -kOffset + 2, kOffset - 2);
  };
  auto key = [&](int64_t x, int64_t y, int64_t z) {
    return static_cast<uint64_t>(x + kOffset) | (static_cast<uint64_t>(y + kOffset) << 21) |
           (static_cast<uint64_t>(z + kOffset) << 42);
  };
  constexpr uint32_t kEnd = 0xffffffffu;
  std::unordered_map<uint64_t, uint32_t> head;
  head.reserve(points.size() / 2 + 16);
  std::vector<uint32_t> next;
  next.reserve(points.size() / 2 + 16);
  const double inv = 1.0 / min_spacing;
  const float r2 = static_cast<float>(min_spacing * min_spacing);
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f& p = points[i];
    if (!p.allFinite()) continue;
    const int64_t cx = cell(p.x() * inv), cy = cell(p.y() * inv), cz = cell(p.z() * inv);
    bool close = false;
    for (int64_t dz = -1; dz <= 1 && !close; ++dz) {
      for (int64_t dy = -1; dy <= 1 && !close; ++dy) {
        for (int64_t dx = -1; dx <= 1 && !close; ++dx) {
          const auto it = head.find(key(cx + dx, cy + dy, cz + dz));
          if (it == head.end()) continue;
          for (uint32_t k = it->second; k != kEnd; k = next[k]) {
            if ((points[kept[k]] - p).squaredNorm() < r2) {
              close = true;
              break;
            }
          }
        }
      }
    }
    if (close) continue;
    const uint32_t slot = static_cast<uint32_t>(kept.size());
    auto [it, inserted] = head.try_emplace(key(cx, cy, cz), slot);
    next.push_back(inserted ? kEnd : it->second);
    it->second = slot;
    kept.push_back(i);
  }
  return kept;
}

PointCloud SelectPoints(const PointCloud& cloud, const std::vector<size_t>& indices) {
  PointCloud out;
  out.points.reserve(indices.size());
  for (size_t i : indices) out.points.push_back(cloud.points[i]);
  if (cloud.has_colors()) {
    for (size_t i : indices) out.colors.push_back(cloud.colors[i]);
  }
  if (cloud.has_confidence()) {
    for (size_t i : indices) out.confidence.push_back(cloud.confidence[i]);
  }
  if (cloud.has_num_views()) {
    for (size_t i : indices) out.num_views.push_back(cloud.num_views[i]);
  }
  return out;
}

}  // namespace adaptive_mvs
