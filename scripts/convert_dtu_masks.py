#!/usr/bin/python3
"""Convert DTU's observability data (MATLAB .mat) to the .obsmask file `amvs evaluate --dtu-mask`
reads (format: include/adaptive_mvs/eval/dtu_observability.h).

Input, from the DTU MVS evaluation package (SampleSet/MVS Data/):
  ObsMask/ObsMask<scan>_10.mat   variables ObsMask (3-D logical), BB (2x3), Res (scalar)
  ObsMask/Plane<scan>.mat        variable P (4-vector), optional

Usage:
  /usr/bin/python3 scripts/convert_dtu_masks.py OBSMASK_DIR OUT_DIR [--scans 1 4 9 ...]
writes OUT_DIR/obs<scan>.obsmask for every scan found (or the ones given).

Needs numpy and scipy (Debian: python3-numpy python3-scipy). This is a one-time conversion; the
C++ side never reads .mat files.
"""
import argparse
import os
import re
import sys


def die(message):
    sys.stderr.write("convert_dtu_masks: " + message + "\n")
    sys.exit(2)


def load_modules():
    try:
        import numpy
        import scipy.io
    except ImportError as e:
        die("needs numpy and scipy, which this Python (%s) lacks (%s). On Debian: "
            "sudo apt-get install python3-numpy python3-scipy" % (sys.executable, e))
    return numpy, scipy.io


def convert(np, sio, obs_path, plane_path, out_path):
    try:
        m = sio.loadmat(obs_path)
    except Exception as e:  # scipy raises several types for corrupt files
        die("%s: cannot read as a MATLAB file: %s" % (obs_path, e))
    for key in ("ObsMask", "BB", "Res"):
        if key not in m:
            die("%s: variable %s missing (expected ObsMask, BB, Res)" % (obs_path, key))
    mask = np.asarray(m["ObsMask"]).astype(np.uint8)
    bb = np.asarray(m["BB"], dtype=np.float64).reshape(-1)
    res = float(np.asarray(m["Res"]).reshape(-1)[0])
    if mask.ndim != 3 or bb.size != 6 or not res > 0:
        die("%s: ObsMask must be 3-D, BB 2x3 and Res > 0 (got %s, %d, %g)"
            % (obs_path, mask.shape, bb.size, res))
    # BB is [min; max] rows in MATLAB: bb (row-major flattening) = x0 y0 z0 x1 y1 z1.
    bb_min = np.asarray(m["BB"], dtype=np.float64)[0]
    plane = None
    if plane_path and os.path.exists(plane_path):
        p = sio.loadmat(plane_path)
        if "P" not in p:
            die("%s: variable P missing" % plane_path)
        plane = np.asarray(p["P"], dtype=np.float64).reshape(-1)
        if plane.size != 4:
            die("%s: P must have 4 numbers, got %d" % (plane_path, plane.size))
    header = ["amvs_dtu_obsmask 1", "res %.17g" % res,
              "bb_min %.17g %.17g %.17g" % tuple(bb_min),
              "dims %d %d %d" % mask.shape]
    if plane is not None:
        header.append("plane %.17g %.17g %.17g %.17g" % tuple(plane))
    header.append("end_header")
    tmp = out_path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(mask.tobytes(order="F"))  # x fastest, as MATLAB stores it
    os.replace(tmp, out_path)
    return mask.shape, plane is not None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("obsmask_dir", help="DTU's ObsMask folder")
    ap.add_argument("out_dir")
    ap.add_argument("--scans", type=int, nargs="*", help="scan numbers (default: all found)")
    a = ap.parse_args()
    if not os.path.isdir(a.obsmask_dir):
        die("%s: not a folder (point at DTU's ObsMask/)" % a.obsmask_dir)
    np, sio = load_modules()
    os.makedirs(a.out_dir, exist_ok=True)
    scans = a.scans
    if not scans:
        scans = sorted(int(g.group(1)) for g in
                       (re.match(r"ObsMask(\d+)_10\.mat$", n) for n in os.listdir(a.obsmask_dir))
                       if g)
    if not scans:
        die("%s: no ObsMask<scan>_10.mat files" % a.obsmask_dir)
    for scan in scans:
        obs = os.path.join(a.obsmask_dir, "ObsMask%d_10.mat" % scan)
        if not os.path.exists(obs):
            die("%s: missing" % obs)
        plane = os.path.join(a.obsmask_dir, "Plane%d.mat" % scan)
        out = os.path.join(a.out_dir, "obs%d.obsmask" % scan)
        shape, has_plane = convert(np, sio, obs, plane, out)
        print("scan %d: mask %dx%dx%d%s -> %s" % (scan, shape[0], shape[1], shape[2],
                                                 ", plane" if has_plane else ", no plane", out))


if __name__ == "__main__":
    main()
