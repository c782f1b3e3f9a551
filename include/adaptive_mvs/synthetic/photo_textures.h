// Photographic textures for the synthetic renderer. Procedural noise has none of the statistics
// of real surfaces (edges at all scales, saturated colour regions, blur, large flat areas), so
// the renderer can also paint primitives with photographs. They are read at render time from
// where Debian's wallpaper packages install them (gnome-backgrounds, plasma-workspace-wallpapers,
// mate-backgrounds, ukui-wallpapers; scripts/setup.sh installs them) and never copied anywhere.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace adaptive_mvs {

// One photograph as linear-RGB albedo, at most PhotoLibrary::Config::max_side pixels across.
struct PhotoImage {
  std::string path;
  int width = 0, height = 0;
  std::vector<float> rgb;  // row-major, 3 floats per pixel, linear (sRGB decoded), [0, 1]
  Eigen::Vector3f mean = Eigen::Vector3f::Zero();
  // Mean absolute luminance difference between neighbouring pixels of the picture scaled to
  // 200 pixels across (sRGB-encoded, [0, 1]): about 0.005 for smooth abstract art, 0.03-0.15 for
  // photographs of leaves, stone, crowds. The renderer prefers detailed pictures.
  float detail = 0.f;

  // Bilinear sample at (u, v) in units of the image width (so v runs to height / width),
  // mirror-repeated beyond the image: a tiled photograph shows no seams.
  Eigen::Vector3f Sample(double u, double v) const;
};

struct PhotoLibraryConfig {
  // Folders searched recursively for .jpg, .jpeg, .png and .webp files.
  std::vector<std::string> dirs;
  int max_side = 640;  // images are downscaled to this many pixels along their longer side
  int min_side = 256;  // files smaller than this (icons, thumbnails) are left out
};

class PhotoLibrary {
 public:
  using Config = PhotoLibraryConfig;

  // The folders of the installed wallpaper packages, or the ':'-separated list in the
  // environment variable AMVS_PHOTO_DIRS when it is set (an empty value disables photographs).
  static std::vector<std::string> DefaultDirs();
  // The library over DefaultDirs(), built on first use. Thread-safe.
  static const PhotoLibrary& Installed();

  // Lists the files (sorted by path, so the same packages give the same indices). Several
  // resolutions of one picture (a KDE wallpaper's contents/images/WxH.*) count once: the
  // smallest that is at least max_side across. Screenshots and previews are left out.
  explicit PhotoLibrary(Config config);

  size_t size() const { return paths_.size(); }
  bool empty() const { return paths_.empty(); }
  const std::string& path(size_t i) const { return paths_.at(i); }
  // Decodes photograph i on first use and keeps it. Thread-safe. Throws InputError naming the
  // file when it cannot be decoded.
  std::shared_ptr<const PhotoImage> Load(size_t i) const;
  // One line: how many photographs from which folders.
  std::string Describe() const;

 private:
  Config config_;
  std::vector<std::string> paths_;
  mutable std::mutex mutex_;
  mutable std::vector<std::shared_ptr<const PhotoImage>> cache_;
};

}  // namespace adaptive_mvs
