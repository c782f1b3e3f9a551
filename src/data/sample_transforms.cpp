#include "adaptive_mvs/data/sample_transforms.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

std::string SizeString(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

// GT pixels per reference-image pixel along x and y.
void GtRatio(const MultiViewSample& s, double* rx, double* ry) {
  const cv::Mat& img = s.reference().image;
  *rx = static_cast<double>(s.depth_gt.cols) / img.cols;
  *ry = static_cast<double>(s.depth_gt.rows) / img.rows;
}

// How many image pixels one GT pixel spans (1 for full-resolution GT), when that is a whole
// number; 0 otherwise.
int GtStride(double ratio) {
  const double inv = 1.0 / ratio;
  const double rounded = std::round(inv);
  return std::abs(inv - rounded) < 1e-6 && rounded >= 1 ? static_cast<int>(rounded) : 0;
}

}  // namespace

cv::Mat ResizeNearest(const cv::Mat& image, int width, int height) {
  if (width <= 0 || height <= 0) {
    throw InputError("", "cannot resize to " + SizeString(width, height));
  }
  std::vector<int> xs(width), ys(height);
  for (int x = 0; x < width; ++x) {
    xs[x] = std::min(image.cols - 1, static_cast<int>(std::floor((x + 0.5) * image.cols / width)));
  }
  for (int y = 0; y < height; ++y) {
    ys[y] = std::min(image.rows - 1, static_cast<int>(std::floor((y + 0.5) * image.rows / height)));
  }
  cv::Mat out(height, width, image.type());
  const size_t elem = image.elemSize();
  for (int y = 0; y < height; ++y) {
    const uchar* src = image.ptr(ys[y]);
    uchar* dst = out.ptr(y);
    for (int x = 0; x < width; ++x) std::memcpy(dst + x * elem, src + xs[x] * elem, elem);
  }
  return out;
}

MultiViewSample ResizeSample(const MultiViewSample& sample, int width, int height) {
  if (width <= 0 || height <= 0) {
    throw InputError(sample.name, "cannot resize a sample to " + SizeString(width, height));
  }
  if (sample.views.empty()) throw InputError(sample.name, "sample has no views");
  MultiViewSample out = sample;
  for (ViewData& v : out.views) {
    if (v.image.cols == width && v.image.rows == height) continue;
    const bool shrink = width < v.image.cols && height < v.image.rows;
    cv::Mat resized;
    cv::resize(v.image, resized, cv::Size(width, height), 0, 0,
               shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
    v.image = resized;
    v.camera = v.camera.Resized(width, height);
  }
  if (sample.has_depth_gt()) {
    double rx, ry;
    GtRatio(sample, &rx, &ry);
    const int gw = std::max(1, static_cast<int>(std::lround(rx * width)));
    const int gh = std::max(1, static_cast<int>(std::lround(ry * height)));
    out.depth_gt = ResizeNearest(sample.depth_gt, gw, gh);
    if (!sample.mask_gt.empty()) out.mask_gt = ResizeNearest(sample.mask_gt, gw, gh);
  }
  return out;
}

MultiViewSample CropSample(const MultiViewSample& sample, int x0, int y0, int width, int height) {
  if (sample.views.empty()) throw InputError(sample.name, "sample has no views");
  MultiViewSample out = sample;
  for (ViewData& v : out.views) {
    if (x0 < 0 || y0 < 0 || width <= 0 || height <= 0 || x0 + width > v.image.cols ||
        y0 + height > v.image.rows) {
      throw InputError(v.image_path, "crop at (" + std::to_string(x0) + ", " + std::to_string(y0) +
                                         ") of " + SizeString(width, height) +
                                         " does not fit the " +
                                         SizeString(v.image.cols, v.image.rows) + " image");
    }
    v.image = v.image(cv::Rect(x0, y0, width, height)).clone();
    v.camera = v.camera.Cropped(x0, y0, width, height);
  }
  if (sample.has_depth_gt()) {
    double rx, ry;
    GtRatio(sample, &rx, &ry);
    const double gx = x0 * rx, gy = y0 * ry, gw = width * rx, gh = height * ry;
    auto whole = [](double v) { return std::abs(v - std::round(v)) < 1e-6; };
    if (!whole(gx) || !whole(gy) || !whole(gw) || !whole(gh)) {
      throw InputError(sample.name,
                       "crop does not fall on the pixel grid of the " +
                           SizeString(sample.depth_gt.cols, sample.depth_gt.rows) +
                           " GT depth: offsets and size must be multiples of the image/GT "
                           "resolution ratio");
    }
    const cv::Rect r(static_cast<int>(std::lround(gx)), static_cast<int>(std::lround(gy)),
                     static_cast<int>(std::lround(gw)), static_cast<int>(std::lround(gh)));
    out.depth_gt = sample.depth_gt(r).clone();
    if (!sample.mask_gt.empty()) out.mask_gt = sample.mask_gt(r).clone();
  }
  return out;
}

MultiViewSample MakeNetworkCompatible(const MultiViewSample& sample,
                                      const NetworkSizeConfig& config) {
  if (sample.views.empty()) throw InputError(sample.name, "sample has no views");
  if (config.multiple < 1) throw InputError(sample.name, "size multiple must be positive");
  const cv::Mat& ref = sample.reference().image;
  double scale = 1.0;
  if (config.max_width > 0)
    scale = std::min(scale, static_cast<double>(config.max_width) / ref.cols);
  if (config.max_height > 0) {
    scale = std::min(scale, static_cast<double>(config.max_height) / ref.rows);
  }
  const int w = std::max(1, static_cast<int>(std::floor(ref.cols * scale + 1e-9)));
  const int h = std::max(1, static_cast<int>(std::floor(ref.rows * scale + 1e-9)));
  bool same = true;
  for (const ViewData& v : sample.views) same = same && v.image.cols == w && v.image.rows == h;
  MultiViewSample out = same ? sample : ResizeSample(sample, w, h);

  int step_x = 1, step_y = 1;
  if (out.has_depth_gt()) {
    double rx, ry;
    GtRatio(out, &rx, &ry);
    step_x = std::max(1, GtStride(rx));
    step_y = std::max(1, GtStride(ry));
  }
  const int mx = std::lcm(config.multiple, step_x), my = std::lcm(config.multiple, step_y);
  const int cw = w / mx * mx, ch = h / my * my;
  if (cw == 0 || ch == 0) {
    throw InputError(sample.name, "image of " + SizeString(w, h) +
                                      " is smaller than one block of " + SizeString(mx, my) +
                                      "; nothing left after cropping");
  }
  if (cw == w && ch == h) return out;
  const int x0 = (w - cw) / 2 / step_x * step_x;
  const int y0 = (h - ch) / 2 / step_y * step_y;
  return CropSample(out, x0, y0, cw, ch);
}

}  // namespace adaptive_mvs
