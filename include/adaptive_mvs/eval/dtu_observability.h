// DTU's observability data for one scan, converted once from the evaluation's MATLAB files
// (ObsMask/ObsMask<scan>_10.mat and ObsMask/Plane<scan>.mat) by scripts/convert_dtu_masks.py.
//
// File format (".obsmask"): an ASCII header, then the mask bytes.
//   amvs_dtu_obsmask 1
//   res <voxel size, mm>
//   bb_min <x> <y> <z>
//   dims <nx> <ny> <nz>
//   plane <a> <b> <c> <d>        (optional line: ground-truth points kept where
//                                 a x + b y + c z + d > 0, as DTU's StlAbovePlane)
//   end_header
//   <nx * ny * nz bytes, x fastest (MATLAB column order), 0 = not observable>
// As in DTU's MATLAB evaluation: an estimated point counts for accuracy when it falls in an
// observable voxel, index round((p - bb_min) / res) (0-based); a ground-truth point counts for
// completeness when it lies above the plane.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace adaptive_mvs {

struct DtuObservability {
  double res = 0;
  Eigen::Vector3d bb_min = Eigen::Vector3d::Zero();
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();
  std::vector<uint8_t> mask;  // nx * ny * nz, x fastest
  bool has_plane = false;
  Eigen::Vector4d plane = Eigen::Vector4d::Zero();

  bool Observable(const Eigen::Vector3f& p) const;  // in the mask (false outside the box)
  bool AbovePlane(const Eigen::Vector3f& p) const;  // true when there is no plane
};

// Throws InputError naming the file for a missing file, a bad header or a truncated mask.
DtuObservability ReadDtuObservability(const std::string& path);
// Writes atomically (used by tests; the script writes the same format).
void WriteDtuObservability(const std::string& path, const DtuObservability& obs);

}  // namespace adaptive_mvs
