// PLY point clouds, our own reader and writer (PCL's io module would pull in VTK).
//
// Writing: binary little endian, one `vertex` element with
//   float x, float y, float z  [uchar red, uchar green, uchar blue]  [float confidence]
//   [int num_views]
// (the bracketed properties only when the cloud has that attribute).
// Reading: format ascii, binary_little_endian or binary_big_endian; the `vertex` element's
// x / y / z (float or double, required), red / green / blue or r / g / b (uchar, or float in
// [0, 1]), confidence (or quality / scalar_confidence) and num_views; every other property and
// element (faces, lists included) is skipped. Comments and obj_info lines are allowed.
#pragma once

#include <string>

#include "adaptive_mvs/fusion/point_cloud.h"

namespace adaptive_mvs {

// Throws InputError naming the file for a missing file, a bad magic line, an unknown format or
// property type, a vertex element without x / y / z, a truncated body or a non-numeric token.
PointCloud ReadPly(const std::string& path);

// Writes atomically (temporary file + rename). Throws InputError for an inconsistent cloud or
// a failed write; an existing file is left untouched then.
void WritePly(const std::string& path, const PointCloud& cloud);

}  // namespace adaptive_mvs
