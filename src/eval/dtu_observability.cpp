#include "adaptive_mvs/eval/dtu_observability.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

bool DtuObservability::Observable(const Eigen::Vector3f& p) const {
  Eigen::Vector3i v;
  for (int a = 0; a < 3; ++a) {
    const double i = std::round((p[a] - bb_min[a]) / res);
    if (!(i >= 0 && i < dims[a])) return false;
    v[a] = static_cast<int>(i);
  }
  const size_t index = static_cast<size_t>(v.x()) +
                       static_cast<size_t>(dims.x()) *
                           (static_cast<size_t>(v.y()) + static_cast<size_t>(dims.y()) * v.z());
  return mask[index] != 0;
}

bool DtuObservability::AbovePlane(const Eigen::Vector3f& p) const {
  if (!has_plane) return true;
  return plane.head<3>().dot(p.cast<double>()) + plane[3] > 0;
}

DtuObservability ReadDtuObservability(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open observability file (missing or unreadable)");
  std::string line;
  if (!std::getline(in, line) || line.rfind("amvs_dtu_obsmask", 0) != 0) {
    throw InputError(path,
                     "not an observability file: first line must be 'amvs_dtu_obsmask 1' "
                     "(convert DTU's ObsMask .mat with scripts/convert_dtu_masks.py)");
  }
  DtuObservability obs;
  bool have_res = false, have_bb = false, have_dims = false, ended = false;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    std::string key;
    s >> key;
    if (key == "end_header") {
      ended = true;
      break;
    } else if (key == "res") {
      have_res = static_cast<bool>(s >> obs.res) && obs.res > 0;
    } else if (key == "bb_min") {
      have_bb = static_cast<bool>(s >> obs.bb_min.x() >> obs.bb_min.y() >> obs.bb_min.z());
    } else if (key == "dims") {
      have_dims = static_cast<bool>(s >> obs.dims.x() >> obs.dims.y() >> obs.dims.z()) &&
                  obs.dims.minCoeff() > 0;
    } else if (key == "plane") {
      obs.has_plane =
          static_cast<bool>(s >> obs.plane[0] >> obs.plane[1] >> obs.plane[2] >> obs.plane[3]);
      if (!obs.has_plane) throw InputError(path, "plane line needs 4 numbers: " + line);
    } else if (!key.empty()) {
      throw InputError(path, "unexpected header line '" + line + "'");
    }
  }
  if (!ended) throw InputError(path, "truncated header: no 'end_header'");
  if (!have_res || !have_bb || !have_dims) {
    throw InputError(path,
                     "header needs valid 'res' (> 0), 'bb_min' (3 numbers) and 'dims' "
                     "(3 positive integers)");
  }
  const size_t n = static_cast<size_t>(obs.dims.x()) * obs.dims.y() * obs.dims.z();
  obs.mask.resize(n);
  in.read(reinterpret_cast<char*>(obs.mask.data()), static_cast<std::streamsize>(n));
  if (static_cast<size_t>(in.gcount()) != n) {
    throw InputError(path, "truncated mask: expected " + std::to_string(n) + " bytes, got " +
                               std::to_string(in.gcount()));
  }
  return obs;
}

void WriteDtuObservability(const std::string& path, const DtuObservability& obs) {
  const size_t n = static_cast<size_t>(obs.dims.x()) * obs.dims.y() * obs.dims.z();
  if (obs.mask.size() != n || !(obs.res > 0)) {
    throw InputError(path, "observability mask size does not match its dims, or res <= 0");
  }
  WriteFileAtomically(path, [&](std::ostream& out) {
    out.precision(17);
    out << "amvs_dtu_obsmask 1\nres " << obs.res << "\nbb_min " << obs.bb_min.x() << " "
        << obs.bb_min.y() << " " << obs.bb_min.z() << "\ndims " << obs.dims.x() << " "
        << obs.dims.y() << " " << obs.dims.z() << "\n";
    if (obs.has_plane) {
      out << "plane " << obs.plane[0] << " " << obs.plane[1] << " " << obs.plane[2] << " "
          << obs.plane[3] << "\n";
    }
    out << "end_header\n";
    out.write(reinterpret_cast<const char*>(obs.mask.data()), static_cast<std::streamsize>(n));
  });
}

}  // namespace adaptive_mvs
