#include "adaptive_mvs/data/pfm.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

bool HostIsLittleEndian() {
  const uint32_t one = 1;
  unsigned char first;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

void SwapBytes(float* data, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    unsigned char* b = reinterpret_cast<unsigned char*>(data + i);
    std::swap(b[0], b[3]);
    std::swap(b[1], b[2]);
  }
}

// Reads one whitespace-delimited header token; PFM headers are "PF\n<w> <h>\n<scale>\n".
std::string Token(std::istream& in) {
  std::string t;
  in >> t;
  return t;
}

}  // namespace

cv::Mat ReadPfm(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open PFM file (missing or unreadable)");
  const std::string magic = Token(in);
  int channels;
  if (magic == "Pf") {
    channels = 1;
  } else if (magic == "PF") {
    channels = 3;
  } else {
    throw InputError(path, "not a PFM file: header starts with '" + magic.substr(0, 8) +
                               "', expected 'Pf' or 'PF'");
  }
  long width = 0, height = 0;
  double scale = 0;
  std::string w = Token(in), h = Token(in), s = Token(in);
  if (s.empty()) {
    throw InputError(path, "truncated PFM header: expected '<width> <height>' and a scale after '" +
                               magic + "'");
  }
  try {
    size_t pos;
    width = std::stol(w, &pos);
    if (pos != w.size()) throw std::invalid_argument(w);
    height = std::stol(h, &pos);
    if (pos != h.size()) throw std::invalid_argument(h);
    scale = std::stod(s, &pos);
    if (pos != s.size()) throw std::invalid_argument(s);
  } catch (const std::exception&) {
    throw InputError(path, "malformed PFM header (expected '<width> <height>' and a scale, got '" +
                               w + " " + h + " " + s + "')");
  }
  if (width <= 0 || height <= 0 || width > 1 << 16 || height > 1 << 16) {
    throw InputError(path, "implausible PFM size " + w + "x" + h);
  }
  if (scale == 0 || !std::isfinite(scale)) throw InputError(path, "PFM scale must be non-zero");
  in.get();  // the single whitespace byte that ends the header
  // Compare with the file size before allocating: a corrupt header must not ask for gigabytes.
  const std::streampos data_start = in.tellg();
  in.seekg(0, std::ios::end);
  const std::streamoff available = in.tellg() - data_start;
  in.seekg(data_start);
  const std::streamoff needed = static_cast<std::streamoff>(width) * height * channels * 4;
  if (available < needed) {
    std::ostringstream msg;
    msg << "truncated PFM data: a " << width << "x" << height << "x" << channels
        << " float image needs " << needed << " bytes after the header, the file has " << available;
    throw InputError(path, msg.str());
  }
  cv::Mat image(static_cast<int>(height), static_cast<int>(width), CV_32FC(channels));
  const size_t row_floats = static_cast<size_t>(width) * channels;
  const bool file_little = scale < 0;
  for (long r = height - 1; r >= 0; --r) {
    float* row = image.ptr<float>(static_cast<int>(r));
    in.read(reinterpret_cast<char*>(row), static_cast<std::streamsize>(row_floats * 4));
    if (in.gcount() != static_cast<std::streamsize>(row_floats * 4)) {
      std::ostringstream msg;
      msg << "truncated PFM data: expected " << width << "x" << height << "x" << channels
          << " floats, file ends in row " << (height - 1 - r) << " of " << height;
      throw InputError(path, msg.str());
    }
    if (file_little != HostIsLittleEndian()) SwapBytes(row, row_floats);
  }
  return image;
}

void WritePfm(const std::string& path, const cv::Mat& image, bool little_endian) {
  if (image.empty() || image.depth() != CV_32F ||
      (image.channels() != 1 && image.channels() != 3)) {
    throw InputError(path, "PFM can only hold CV_32FC1 or CV_32FC3 images");
  }
  WriteFileAtomically(path, [&](std::ostream& out) {
    out << (image.channels() == 1 ? "Pf" : "PF") << "\n"
        << image.cols << " " << image.rows << "\n"
        << (little_endian ? "-1.0" : "1.0") << "\n";
    const size_t row_floats = static_cast<size_t>(image.cols) * image.channels();
    std::vector<float> buffer(row_floats);
    for (int r = image.rows - 1; r >= 0; --r) {
      std::memcpy(buffer.data(), image.ptr<float>(r), row_floats * 4);
      if (little_endian != HostIsLittleEndian()) SwapBytes(buffer.data(), row_floats);
      out.write(reinterpret_cast<const char*>(buffer.data()),
                static_cast<std::streamsize>(row_floats * 4));
    }
  });
}

}  // namespace adaptive_mvs
