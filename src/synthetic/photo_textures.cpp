#include "adaptive_mvs/synthetic/photo_textures.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <regex>
#include <sstream>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace fs = std::filesystem;
namespace {

bool IsImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".webp";
}

bool IsPreview(const std::string& name) {
  std::string lower = name;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return lower.find("screenshot") != std::string::npos ||
         lower.find("preview") != std::string::npos || lower.find("thumb") != std::string::npos;
}

// A file named after its resolution ("2560x1600.jpg", "Elephants_3840x2160.jpg") is one of
// several renderings of the same picture: they share a key, and the size is parsed.
struct Candidate {
  std::string path;
  int width = 0, height = 0;  // from the name; 0 = unknown
};

std::string GroupKey(const fs::path& p, Candidate* c) {
  static const std::regex kSized(R"(^(.*?)_?(\d{3,5})x(\d{3,5})$)");
  const std::string stem = p.stem().string();
  std::smatch m;
  if (std::regex_match(stem, m, kSized)) {
    c->width = std::stoi(m[2].str());
    c->height = std::stoi(m[3].str());
    return (p.parent_path() / m[1].str()).string();
  }
  return (p.parent_path() / stem).string();
}

// Of several renderings: landscape before portrait, then the smallest at least max_side
// across, else the largest.
const Candidate& Choose(const std::vector<Candidate>& group, int max_side) {
  const Candidate* best = &group.front();
  auto rank = [&](const Candidate& c) {
    const bool landscape = c.width >= c.height;
    const bool big_enough = std::max(c.width, c.height) >= max_side;
    const double area = static_cast<double>(c.width) * c.height;
    return std::make_tuple(landscape, big_enough, big_enough ? -area : area);
  };
  for (const Candidate& c : group) {
    if (rank(c) > rank(*best)) best = &c;
  }
  return *best;
}

float SrgbToLinear(float v) {
  return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}

double Mirror(double x, double period) {
  // Triangle wave: 0..period..0 with period 2 * period.
  const double m = std::fmod(std::abs(x), 2 * period);
  return m <= period ? m : 2 * period - m;
}

}  // namespace

Eigen::Vector3f PhotoImage::Sample(double u, double v) const {
  if (width <= 0 || height <= 0) return mean;
  // Mirror the continuous coordinate (pixel i covers [i, i + 1)), then move to pixel centres.
  const double x = Mirror(u * width, width) - 0.5;
  const double y = Mirror(v * width, height) - 0.5;
  const double xf = std::clamp(x, 0.0, width - 1.0), yf = std::clamp(y, 0.0, height - 1.0);
  const int x0 = static_cast<int>(std::floor(xf)), y0 = static_cast<int>(std::floor(yf));
  const int x1 = std::min(x0 + 1, width - 1), y1 = std::min(y0 + 1, height - 1);
  const float ax = static_cast<float>(xf - x0), ay = static_cast<float>(yf - y0);
  auto at = [&](int xx, int yy) {
    const float* p = &rgb[(static_cast<size_t>(yy) * width + xx) * 3];
    return Eigen::Vector3f(p[0], p[1], p[2]);
  };
  return (at(x0, y0) * (1 - ax) + at(x1, y0) * ax) * (1 - ay) +
         (at(x0, y1) * (1 - ax) + at(x1, y1) * ax) * ay;
}

std::vector<std::string> PhotoLibrary::DefaultDirs() {
  if (const char* env = std::getenv("AMVS_PHOTO_DIRS")) {
    std::vector<std::string> dirs;
    std::stringstream ss(env);
    std::string d;
    while (std::getline(ss, d, ':')) {
      if (!d.empty()) dirs.push_back(d);
    }
    return dirs;
  }
  return {"/usr/share/wallpapers", "/usr/share/backgrounds"};
}

const PhotoLibrary& PhotoLibrary::Installed() {
  static const PhotoLibrary library(Config{DefaultDirs()});
  return library;
}

PhotoLibrary::PhotoLibrary(Config config) : config_(std::move(config)) {
  if (config_.max_side < 16 || config_.min_side < 1) {
    throw InputError("photo library", "max_side must be >= 16 and min_side >= 1");
  }
  std::map<std::string, std::vector<Candidate>> groups;
  for (const std::string& dir : config_.dirs) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) continue;
    for (fs::recursive_directory_iterator
             it(dir, fs::directory_options::skip_permission_denied, ec),
         end;
         it != end; it.increment(ec)) {
      if (ec) break;
      if (!it->is_regular_file(ec) || !IsImageFile(it->path())) continue;
      if (IsPreview(it->path().filename().string())) continue;
      Candidate c;
      c.path = it->path().string();
      groups[GroupKey(it->path(), &c)].push_back(c);
    }
  }
  for (const auto& [key, group] : groups) {
    const Candidate& c = Choose(group, config_.max_side);
    // Formats this OpenCV cannot decode (webp without libwebp) are left out up front.
    if (!cv::haveImageReader(c.path)) continue;
    paths_.push_back(c.path);
  }
  std::sort(paths_.begin(), paths_.end());
  cache_.resize(paths_.size());
}

std::shared_ptr<const PhotoImage> PhotoLibrary::Load(size_t i) const {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (cache_.at(i)) return cache_[i];
  }
  const std::string& file = paths_.at(i);
  cv::Mat bgr = cv::imread(file, cv::IMREAD_COLOR);
  if (bgr.empty()) {
    throw InputError(file,
                     "cannot decode this photograph; reinstall its package or set "
                     "AMVS_PHOTO_DIRS to folders that hold readable images");
  }
  if (std::min(bgr.cols, bgr.rows) < config_.min_side) {
    throw InputError(file, "photograph is only " + std::to_string(bgr.cols) + "x" +
                               std::to_string(bgr.rows) + " pixels; need at least " +
                               std::to_string(config_.min_side) + " on each side");
  }
  // Detail measured at a fixed size, so that it does not depend on the file's resolution.
  cv::Mat gray, small;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  cv::resize(gray, small, cv::Size(200, std::max(2, 200 * bgr.rows / bgr.cols)), 0, 0,
             cv::INTER_AREA);
  small.convertTo(small, CV_32F, 1.0 / 255);
  double differences = 0;
  for (int y = 0; y + 1 < small.rows; ++y) {
    for (int x = 0; x + 1 < small.cols; ++x) {
      const float v = small.at<float>(y, x);
      differences +=
          std::abs(small.at<float>(y, x + 1) - v) + std::abs(small.at<float>(y + 1, x) - v);
    }
  }
  const float detail =
      static_cast<float>(differences / (static_cast<double>(small.rows - 1) * (small.cols - 1)));
  const double scale = static_cast<double>(config_.max_side) / std::max(bgr.cols, bgr.rows);
  if (scale < 1) cv::resize(bgr, bgr, cv::Size(), scale, scale, cv::INTER_AREA);
  auto image = std::make_shared<PhotoImage>();
  image->path = file;
  image->width = bgr.cols;
  image->height = bgr.rows;
  image->rgb.resize(static_cast<size_t>(bgr.cols) * bgr.rows * 3);
  // One table for the 256 sRGB codes.
  float lut[256];
  for (int k = 0; k < 256; ++k) lut[k] = SrgbToLinear(k / 255.f);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int y = 0; y < bgr.rows; ++y) {
    const cv::Vec3b* row = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      float* out = &image->rgb[(static_cast<size_t>(y) * bgr.cols + x) * 3];
      for (int c = 0; c < 3; ++c) {
        out[c] = lut[row[x][2 - c]];
        sum[c] += out[c];
      }
    }
  }
  image->mean = (sum / (static_cast<double>(bgr.cols) * bgr.rows)).cast<float>();
  image->detail = detail;
  std::lock_guard<std::mutex> lock(mutex_);
  if (!cache_[i]) cache_[i] = std::move(image);
  return cache_[i];
}

std::string PhotoLibrary::Describe() const {
  std::string dirs;
  for (const std::string& d : config_.dirs) dirs += (dirs.empty() ? "" : ", ") + d;
  return std::to_string(paths_.size()) + " photographs under " + (dirs.empty() ? "(none)" : dirs);
}

}  // namespace adaptive_mvs
