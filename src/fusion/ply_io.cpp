#include "adaptive_mvs/fusion/ply_io.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ParseType(const std::string& s, PlyType* t) {
  static const std::pair<const char*, PlyType> kNames[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},    {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},  {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},    {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [name, type] : kNames) {
    if (s == name) {
      *t = type;
      return true;
    }
  }
  return false;
}

size_t TypeSize(PlyType t) {
  switch (t) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 1;
}

struct Property {
  std::string name;
  PlyType type = PlyType::kFloat32;
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct Element {
  std::string name;
  size_t count = 0;
  std::vector<Property> properties;
};

enum class Format { kAscii, kBinaryLittle, kBinaryBig };

bool HostIsLittleEndian() {
  const uint16_t one = 1;
  uint8_t first;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

// Reads one binary value of type t at p (advancing p), swapping bytes when needed.
double ReadBinary(const char*& p, PlyType t, bool swap) {
  unsigned char b[8];
  const size_t n = TypeSize(t);
  std::memcpy(b, p, n);
  p += n;
  if (swap) std::reverse(b, b + n);
  switch (t) {
    case PlyType::kInt8: {
      int8_t v;
      std::memcpy(&v, b, 1);
      return v;
    }
    case PlyType::kUint8:
      return b[0];
    case PlyType::kInt16: {
      int16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    case PlyType::kUint16: {
      uint16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    case PlyType::kInt32: {
      int32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case PlyType::kUint32: {
      uint32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case PlyType::kFloat32: {
      float v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case PlyType::kFloat64: {
      double v;
      std::memcpy(&v, b, 8);
      return v;
    }
  }
  return 0;
}

// Where each attribute comes from within the vertex element (-1 = absent).
struct VertexLayout {
  int x = -1, y = -1, z = -1, r = -1, g = -1, b = -1, confidence = -1, num_views = -1;
  bool float_color = false;
};

VertexLayout FindVertexLayout(const Element& e, const std::string& path) {
  VertexLayout l;
  for (size_t i = 0; i < e.properties.size(); ++i) {
    const Property& p = e.properties[i];
    const int k = static_cast<int>(i);
    if (p.is_list) continue;
    const std::string& n = p.name;
    if (n == "x")
      l.x = k;
    else if (n == "y")
      l.y = k;
    else if (n == "z")
      l.z = k;
    else if (n == "red" || n == "r" || n == "diffuse_red")
      l.r = k;
    else if (n == "green" || n == "g" || n == "diffuse_green")
      l.g = k;
    else if (n == "blue" || n == "b" || n == "diffuse_blue")
      l.b = k;
    else if (n == "confidence" || n == "quality" || n == "scalar_confidence")
      l.confidence = k;
    else if (n == "num_views" || n == "views")
      l.num_views = k;
  }
  if (l.x < 0 || l.y < 0 || l.z < 0) {
    throw InputError(path,
                     "the vertex element has no x, y and z properties; a point cloud PLY "
                     "needs 'property float x' / y / z");
  }
  const bool has_color = l.r >= 0 && l.g >= 0 && l.b >= 0;
  if (!has_color) l.r = l.g = l.b = -1;
  if (has_color) {
    const PlyType t = e.properties[l.r].type;
    l.float_color = t == PlyType::kFloat32 || t == PlyType::kFloat64;
  }
  return l;
}

uint8_t ToColor(double v, bool float_color) {
  if (float_color) v *= 255.0;
  if (!(v >= 0)) return 0;
  return static_cast<uint8_t>(std::min(255.0, std::round(v)));
}

// A double property as float: values beyond the float range (a header with the wrong type or
// endianness reads them) are refused, never converted (that is undefined).
float AsFloat(double v, const std::string& path, size_t vertex, const char* what) {
  if (std::isfinite(v) && std::abs(v) > std::numeric_limits<float>::max()) {
    throw InputError(path, "vertex " + std::to_string(vertex) + ": " + what + " " +
                               std::to_string(v) +
                               " is beyond the float range (does the header give the right type "
                               "and endianness?)");
  }
  return static_cast<float>(v);
}

void StoreVertex(const std::vector<double>& values, const VertexLayout& l, PointCloud& cloud,
                 const std::string& path, size_t vertex) {
  cloud.points.emplace_back(AsFloat(values[l.x], path, vertex, "x"),
                            AsFloat(values[l.y], path, vertex, "y"),
                            AsFloat(values[l.z], path, vertex, "z"));
  if (l.r >= 0) {
    cloud.colors.push_back({ToColor(values[l.r], l.float_color),
                            ToColor(values[l.g], l.float_color),
                            ToColor(values[l.b], l.float_color)});
  }
  if (l.confidence >= 0) {
    cloud.confidence.push_back(AsFloat(values[l.confidence], path, vertex, "confidence"));
  }
  if (l.num_views >= 0) {
    const double n = values[l.num_views];
    if (!(n >= 0 && n <= std::numeric_limits<int32_t>::max())) {
      throw InputError(path, "vertex " + std::to_string(vertex) + ": num_views " +
                                 std::to_string(n) + " is not a count of views");
    }
    cloud.num_views.push_back(static_cast<int32_t>(n));
  }
}

std::string Trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\r' || s.back() == ' ' || s.back() == '\t')) s.pop_back();
  return s;
}

// ASCII body: numbers separated by white space, one element instance per line by convention
// (we do not insist on the line structure, only on the count of numbers).
class AsciiTokens {
 public:
  AsciiTokens(const std::string& body, const std::string& path) : p_(body.c_str()), path_(path) {}
  double Next(const std::string& where) {
    while (*p_ == ' ' || *p_ == '\t' || *p_ == '\n' || *p_ == '\r') ++p_;
    if (*p_ == '\0') throw InputError(path_, "truncated ASCII body: " + where + " is missing");
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(p_, &end);
    if (end == p_) {
      const std::string token(p_, std::find_if(p_, p_ + 16, [](char c) {
                                return c == '\0' || c == ' ' || c == '\n' || c == '\r';
                              }));
      throw InputError(path_, "non-numeric token '" + token + "' at " + where);
    }
    p_ = end;
    return v;
  }

 private:
  const char* p_;
  std::string path_;
};

// A property line after 'property': '<type> <name>' or 'list <count type> <item type> <name>'.
Property ParseProperty(std::istringstream& s, const std::string& line, const std::string& where,
                       const std::string& path) {
  Property p;
  std::string type;
  s >> type;
  if (type == "list") {
    std::string count_type, item_type;
    s >> count_type >> item_type >> p.name;
    p.is_list = true;
    if (!ParseType(count_type, &p.count_type) || !ParseType(item_type, &p.type)) {
      throw InputError(path, where + ": unknown list type in '" + line + "'");
    }
  } else {
    s >> p.name;
    if (!ParseType(type, &p.type)) {
      throw InputError(path, where + ": unknown property type '" + type + "'");
    }
  }
  return p;
}

// The header up to 'end_header', after the 'ply' line: the format and the elements.
void ReadHeader(std::istream& in, const std::string& path, Format* format,
                std::vector<Element>* elements) {
  std::string line;
  bool have_format = false;
  int line_no = 1;
  bool ended = false;
  while (std::getline(in, line)) {
    ++line_no;
    if (line_no > 10000) throw InputError(path, "PLY header has no 'end_header' in 10000 lines");
    line = Trimmed(line);
    std::istringstream s(line);
    std::string keyword;
    s >> keyword;
    const std::string where = "header line " + std::to_string(line_no);
    if (keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "end_header") {
      ended = true;
      break;
    }
    if (keyword == "format") {
      std::string f, version;
      s >> f >> version;
      if (f == "ascii")
        *format = Format::kAscii;
      else if (f == "binary_little_endian")
        *format = Format::kBinaryLittle;
      else if (f == "binary_big_endian")
        *format = Format::kBinaryBig;
      else
        throw InputError(path, where + ": unknown format '" + f + "'");
      have_format = true;
    } else if (keyword == "element") {
      Element e;
      long long count = -1;
      s >> e.name >> count;
      if (e.name.empty() || !s || count < 0) {
        throw InputError(path, where + ": expected 'element <name> <count>', got '" + line + "'");
      }
      e.count = static_cast<size_t>(count);
      elements->push_back(e);
    } else if (keyword == "property") {
      if (elements->empty()) throw InputError(path, where + ": property before any element");
      Property p = ParseProperty(s, line, where, path);
      if (p.name.empty()) throw InputError(path, where + ": property without a name");
      elements->back().properties.push_back(p);
    } else {
      throw InputError(path, where + ": unexpected keyword '" + keyword + "'");
    }
  }
  if (!ended) throw InputError(path, "truncated PLY header: no 'end_header' line");
  if (!have_format) throw InputError(path, "PLY header has no 'format' line");
}

// An ASCII body, up to the last vertex.
void ReadAsciiBody(const std::string& body, const std::vector<Element>& elements,
                   const Element* vertex, const VertexLayout& layout, const std::string& path,
                   PointCloud& cloud) {
  std::vector<double> values;
  AsciiTokens tokens(body, path);
  for (const Element& e : elements) {
    const bool is_vertex = &e == vertex;
    for (size_t i = 0; i < e.count; ++i) {
      const std::string where = e.name + " " + std::to_string(i);
      values.assign(e.properties.size(), 0.0);
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const Property& p = e.properties[k];
        if (p.is_list) {
          const double n = tokens.Next(where + " list length");
          if (!(n >= 0) || n > 1e6) throw InputError(path, where + ": bad list length");
          for (long j = 0; j < static_cast<long>(n); ++j) tokens.Next(where + " list item");
        } else {
          values[k] = tokens.Next(where + " property " + p.name);
        }
      }
      if (is_vertex) StoreVertex(values, layout, cloud, path, i);
    }
    if (is_vertex) break;  // nothing after the vertices is needed
  }
}

// A binary body of the given byte order, up to the last vertex.
void ReadBinaryBody(const std::string& body, bool swap, const std::vector<Element>& elements,
                    const Element* vertex, const VertexLayout& layout, const std::string& path,
                    PointCloud& cloud) {
  std::vector<double> values;
  const char* p = body.data();
  const char* end = body.data() + body.size();
  for (const Element& e : elements) {
    const bool is_vertex = &e == vertex;
    size_t fixed = 0;
    bool has_list = false;
    for (const Property& prop : e.properties) {
      has_list = has_list || prop.is_list;
      fixed += prop.is_list ? TypeSize(prop.count_type) : TypeSize(prop.type);
    }
    if (!has_list && static_cast<double>(fixed) * e.count > static_cast<double>(end - p)) {
      throw InputError(path, "truncated binary body: element '" + e.name + "' needs " +
                                 std::to_string(fixed * e.count) + " bytes for " +
                                 std::to_string(e.count) + " entries, only " +
                                 std::to_string(end - p) + " left");
    }
    for (size_t i = 0; i < e.count; ++i) {
      values.assign(e.properties.size(), 0.0);
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const Property& prop = e.properties[k];
        if (prop.is_list) {
          if (static_cast<size_t>(end - p) < TypeSize(prop.count_type)) {
            throw InputError(path, "truncated binary body in " + e.name + " " + std::to_string(i));
          }
          const double n = ReadBinary(p, prop.count_type, swap);
          const double bytes = n * static_cast<double>(TypeSize(prop.type));
          if (!(n >= 0) || bytes > static_cast<double>(end - p)) {
            throw InputError(path, "truncated binary body or bad list length in " + e.name + " " +
                                       std::to_string(i));
          }
          p += static_cast<size_t>(bytes);
        } else {
          if (static_cast<size_t>(end - p) < TypeSize(prop.type)) {
            throw InputError(path, "truncated binary body in " + e.name + " " + std::to_string(i));
          }
          values[k] = ReadBinary(p, prop.type, swap);
        }
      }
      if (is_vertex) StoreVertex(values, layout, cloud, path, i);
    }
    if (is_vertex) break;
  }
}

}  // namespace

PointCloud ReadPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open PLY file (missing or unreadable)");
  std::string line;
  if (!std::getline(in, line) || Trimmed(line) != "ply") {
    throw InputError(path, "not a PLY file: the first line must be 'ply'");
  }
  Format format = Format::kAscii;
  std::vector<Element> elements;
  ReadHeader(in, path, &format, &elements);
  const auto vertex_it = std::find_if(elements.begin(), elements.end(),
                                      [](const Element& e) { return e.name == "vertex"; });
  if (vertex_it == elements.end()) throw InputError(path, "PLY file has no 'vertex' element");
  const VertexLayout layout = FindVertexLayout(*vertex_it, path);
  const std::string body((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());

  PointCloud cloud;
  // No more than the body can hold (every property takes at least one byte, or a digit and a
  // separator in ASCII): a header that declares 10^12 vertices is a clear error below, not an
  // allocation failure here.
  const size_t per_vertex = std::max<size_t>(1, vertex_it->properties.size());
  cloud.Reserve(std::min<size_t>(vertex_it->count, body.size() / per_vertex));
  if (format == Format::kAscii) {
    ReadAsciiBody(body, elements, &*vertex_it, layout, path, cloud);
  } else {
    const bool swap = (format == Format::kBinaryLittle) != HostIsLittleEndian();
    ReadBinaryBody(body, swap, elements, &*vertex_it, layout, path, cloud);
  }
  return cloud;
}

void WritePly(const std::string& path, const PointCloud& cloud) {
  cloud.CheckConsistent(path);
  const bool little = HostIsLittleEndian();
  WriteFileAtomically(path, [&](std::ostream& out) {
    out << "ply\nformat binary_little_endian 1.0\ncomment written by adaptive_mvs\n"
        << "element vertex " << cloud.size() << "\n"
        << "property float x\nproperty float y\nproperty float z\n";
    if (cloud.has_colors())
      out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    if (cloud.has_confidence()) out << "property float confidence\n";
    if (cloud.has_num_views()) out << "property int num_views\n";
    out << "end_header\n";
    const size_t stride = 12 + (cloud.has_colors() ? 3 : 0) + (cloud.has_confidence() ? 4 : 0) +
                          (cloud.has_num_views() ? 4 : 0);
    constexpr size_t kChunk = 65536;
    std::vector<char> buffer;
    buffer.reserve(kChunk * stride);
    auto put4 = [&](const void* v) {
      char b[4];
      std::memcpy(b, v, 4);
      if (!little) std::reverse(b, b + 4);
      buffer.insert(buffer.end(), b, b + 4);
    };
    for (size_t i = 0; i < cloud.size(); ++i) {
      const Eigen::Vector3f& q = cloud.points[i];
      put4(&q.x());
      put4(&q.y());
      put4(&q.z());
      if (cloud.has_colors()) {
        buffer.insert(buffer.end(), reinterpret_cast<const char*>(cloud.colors[i].data()),
                      reinterpret_cast<const char*>(cloud.colors[i].data()) + 3);
      }
      if (cloud.has_confidence()) put4(&cloud.confidence[i]);
      if (cloud.has_num_views()) put4(&cloud.num_views[i]);
      if (buffer.size() >= kChunk * stride) {
        out.write(buffer.data(), static_cast<std::streamsize>(buffer.size()));
        buffer.clear();
      }
    }
    out.write(buffer.data(), static_cast<std::streamsize>(buffer.size()));
  });
}

}  // namespace adaptive_mvs
