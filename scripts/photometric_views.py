#!/usr/bin/env python3
"""Which depth explains the images better, and with which views: a check of the self-supervised
signal on a TUM RGB-D sequence, independent of the network's own loss code.

For every keyframe of `amvs adapt-bag` runs over a bag of the sequence (the runs must keep their
depth maps: no --no-images), each source `gap` frames away (negative: earlier frames, like the
cost volume's neighbours; positive: later frames the network never saw for that keyframe) is
warped into the reference with (a) the sensor's depth and (b) each run's published depth, and
the mean absolute grey-level difference over the pixels where every depth is valid is printed,
on the grid of the published depth (the images box-filtered to it). With two runs, it also
counts at how many keyframes the photometric error and the AbsRel prefer the same run.

  /usr/bin/python3 scripts/photometric_views.py TUM_DIR RUN [RUN_B] [--gaps -30,-15,15,30]

Assumes the bag was written by `amvs make-bag TUM_DIR --format tum --rate 30` (frame i at bag
time 1e9 + i / 30 s, 640x480 images cropped to 640x448 by the pipeline's 320x224 input).
"""
import argparse
import csv
import math
import os
import sys

import numpy as np
from PIL import Image

from pfm_io import read_pfm

K_TUM = np.array([[535.4, 0, 320.1], [0, 539.2, 247.6], [0, 0, 1]])


def quat_pose(t, q):
    x, y, z, w = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = r, t
    return T


def load_tum(root):
    """(rgb path, depth path, T_world_cam) of every associated.txt line whose files exist."""
    frames = []
    with open(os.path.join(root, "associated.txt")) as f:
        for line in f:
            p = line.split()
            if not p or p[0].startswith("#") or len(p) < 12:
                continue
            rgb, dep = os.path.join(root, p[9]), os.path.join(root, p[11])
            if os.path.exists(rgb) and os.path.exists(dep):
                frames.append((rgb, dep, quat_pose(np.array(p[1:4], float), np.array(p[4:8], float))))
    if not frames:
        sys.exit(f"photometric_views: no usable frame in {root}/associated.txt")
    return frames


def grey(path):
    return np.asarray(Image.open(path).convert("L"), dtype=np.float64) / 255.0


def box(img, f):
    h, w = img.shape
    return img[:h // f * f, :w // f * f].reshape(h // f, f, w // f, f).mean(axis=(1, 3))


def warp_error(ref, src, depth, T_ref, T_src, K, mask):
    """Per-pixel |ref - src warped with depth| (NaN where invalid or out of view)."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    m = mask & (depth > 0) & np.isfinite(depth)
    z = depth[m]
    pts = np.linalg.inv(K) @ np.stack([u[m] * z, v[m] * z, z])
    T = np.linalg.inv(T_src) @ T_ref
    p = K @ (T[:3, :3] @ pts + T[:3, 3:4])
    us, vs = p[0] / p[2], p[1] / p[2]
    ok = (p[2] > 0.05) & (us >= 0) & (us < w - 1) & (vs >= 0) & (vs < h - 1)
    u0, v0 = np.floor(us[ok]).astype(int), np.floor(vs[ok]).astype(int)
    a, b = us[ok] - u0, vs[ok] - v0
    s = (src[v0, u0] * (1 - a) * (1 - b) + src[v0, u0 + 1] * a * (1 - b) +
         src[v0 + 1, u0] * (1 - a) * b + src[v0 + 1, u0 + 1] * a * b)
    e = np.full(z.shape, np.nan)
    e[ok] = np.abs(s - ref[m][ok])
    out = np.full(depth.shape, np.nan)
    out[m] = e
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tum")
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--gaps", default="-30,-15,15,30")
    a = ap.parse_args()
    if len(a.runs) > 2:
        sys.exit("photometric_views: one or two runs")
    gaps = [int(g) for g in a.gaps.split(",")]
    frames = load_tum(a.tum)
    tables = []
    for run in a.runs:
        path = os.path.join(run, "keyframes.csv")
        try:
            with open(path) as f:
                tables.append({r["keyframe"]: r for r in csv.DictReader(f)})
        except OSError as e:
            sys.exit(f"photometric_views: cannot read {path}: {e}")
    names = ["sensor depth"] + [os.path.basename(os.path.normpath(r)) for r in a.runs]
    sums = {g: np.zeros(len(names)) for g in gaps}
    prefer = {g: 0 for g in gaps}
    absrel = np.zeros(len(a.runs))
    n = 0
    for key, row in tables[0].items():
        if any(key not in t for t in tables):
            continue
        depths = []
        for run in a.runs:
            p = os.path.join(run, "depth", "%06d.pfm" % int(key))
            if os.path.exists(p):
                try:
                    depths.append(read_pfm(p).astype(np.float64))
                except (OSError, ValueError) as e:
                    sys.exit(f"photometric_views: {e}")
        i = int(round((float(row["stamp"]) - 1e9) * 30))
        if len(depths) != len(a.runs) or not all(0 <= i + g < len(frames) for g in gaps):
            continue
        h, w = depths[0].shape
        f = 640 // w
        top = (480 - 448) // 2
        gt_full = np.asarray(Image.open(frames[i][1]), dtype=np.float64)[top:top + 448] / 5000.0
        gt = gt_full[f // 2::f, f // 2::f][:h, :w]
        K = K_TUM.copy()
        K[1, 2] -= top
        K[:2] /= f
        K[0, 2] = (K_TUM[0, 2] + 0.5) / f - 0.5
        K[1, 2] = (K_TUM[1, 2] - top + 0.5) / f - 0.5
        mask = (gt > 0) & np.logical_and.reduce([np.isfinite(d) & (d > 0) for d in depths])
        if mask.sum() < 100:
            continue
        ref = box(grey(frames[i][0])[top:top + 448], f)
        for k, d in enumerate(depths):
            absrel[k] += np.mean(np.abs(d[mask] - gt[mask]) / gt[mask])
        better_abs = len(depths) == 2 and (np.mean(np.abs(depths[1][mask] - gt[mask]) / gt[mask]) <
                                           np.mean(np.abs(depths[0][mask] - gt[mask]) / gt[mask]))
        for g in gaps:
            src = box(grey(frames[i + g][0])[top:top + 448], f)
            errs = [warp_error(ref, src, d, frames[i][2], frames[i + g][2], K, mask)
                    for d in [gt] + depths]
            both = np.logical_and.reduce([np.isfinite(e) for e in errs])
            vals = np.array([e[both].mean() for e in errs])
            sums[g] += vals
            if len(depths) == 2:
                prefer[g] += (vals[2] < vals[1]) == better_abs
        n += 1
    if n == 0:
        sys.exit("photometric_views: no keyframe with depth maps in every run and every gap")
    print(f"{n} keyframes; AbsRel on the common pixels: " +
          ", ".join(f"{names[k + 1]} {absrel[k] / n:.4f}" for k in range(len(a.runs))))
    print("| source gap (frames) | " + " | ".join(names) +
          (" | keyframes where photometric and AbsRel agree |" if len(a.runs) == 2 else " |"))
    print("|---" * (len(names) + 1 + (len(a.runs) == 2)) + "|")
    for g in gaps:
        cells = " | ".join(f"{v / n:.4f}" for v in sums[g])
        agree = f" | {prefer[g]} of {n}" if len(a.runs) == 2 else ""
        print(f"| {g:+d} | {cells}{agree} |")


if __name__ == "__main__":
    main()
