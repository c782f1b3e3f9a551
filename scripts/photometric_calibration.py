#!/usr/bin/env python3
"""Which intrinsics explain a posed RGB-D sequence: each frame's colour warped into another
frame with the sensor's depth and the ground-truth poses, under several camera models.

The mean absolute grey-level difference (0..255) over the pixels where the warp lands inside
the other image is printed per pair and per model; the lowest is the model whose geometry
agrees with the poses and the depth. Independent of the project's readers (numpy only), so it
checks what they are told to do. TUM RGB-D layout (rgb.txt, depth.txt, groundtruth.txt) or
ICL-NUIM's (associations.txt depth-first, *.gt.freiburg, frame numbers as stamps).

  /usr/bin/python3 scripts/photometric_calibration.py SEQ_DIR --models fr1 [--pairs 100:115,...]

--models fr1: ROS default K, calibrated K, calibrated K with colour and depth undistorted,
              calibrated K with only the colour undistorted;
--models icl: fy = -480 as given, fy = +480, fy = +480 with the y axes of camera and world
              flipped (what the reader does).
"""
import argparse
import glob
import math
import os
import sys

import numpy as np
from PIL import Image

FR1_K = (517.3, 516.5, 318.6, 255.3)
FR1_D = (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
ROS_K = (525.0, 525.0, 319.5, 239.5)
ICL_K = (481.20, -480.00, 319.5, 239.5)


def read_list(path):
    rows = []
    for line in open(path):
        if line.strip() and not line.startswith('#'):
            rows.append(line.split())
    return rows


def quat_to_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def pose_at(gt, stamp):
    stamps = gt[:, 0]
    k = int(np.searchsorted(stamps, stamp))
    k = min(max(k, 1), len(stamps) - 1)
    a, b = gt[k - 1], gt[k]
    t = 0.0 if b[0] == a[0] else float(np.clip((stamp - a[0]) / (b[0] - a[0]), 0, 1))
    qa, qb = a[4:8], b[4:8]
    if np.dot(qa, qb) < 0:
        qb = -qb
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix((1 - t) * qa + t * qb)  # nlerp: samples 10 ms apart
    T[:3, 3] = (1 - t) * a[1:4] + t * b[1:4]
    return T


def frames_of(seq):
    """[(stamp, rgb path, depth path)] in time order, and the ground truth array."""
    if os.path.exists(os.path.join(seq, 'rgb.txt')):
        rgb = [(float(r[0]), r[1]) for r in read_list(os.path.join(seq, 'rgb.txt'))]
        depth = [(float(r[0]), r[1]) for r in read_list(os.path.join(seq, 'depth.txt'))]
        dstamps = np.array([d[0] for d in depth])
        frames = []
        for t, f in rgb:
            k = int(np.argmin(np.abs(dstamps - t)))
            if abs(dstamps[k] - t) < 0.02:
                frames.append((t, os.path.join(seq, f), os.path.join(seq, depth[k][1])))
        gt_path = os.path.join(seq, 'groundtruth.txt')
    else:
        frames = []
        for r in read_list(os.path.join(seq, 'associations.txt')):
            if r[1].startswith('depth'):
                frames.append((float(r[2]), os.path.join(seq, r[3]), os.path.join(seq, r[1])))
            else:
                frames.append((float(r[0]), os.path.join(seq, r[1]), os.path.join(seq, r[3])))
        gt_path = glob.glob(os.path.join(seq, '*.gt.freiburg'))[0]
    gt = np.array([[float(v) for v in r] for r in read_list(gt_path)])
    gt = gt[np.argsort(gt[:, 0])]
    frames.sort()
    return frames, gt


def grey(path):
    return np.asarray(Image.open(path).convert('L'), dtype=np.float64)


def depth_m(path):
    return np.asarray(Image.open(path), dtype=np.float64) / 5000.0


def distort_maps(K, d, w, h):
    """For every pixel of the undistorted image, its position in the recorded one."""
    fx, fy, cx, cy = K
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    x, y = (u - cx) / fx, (v - cy) / fy
    r2 = x * x + y * y
    radial = 1 + d[0] * r2 + d[1] * r2 ** 2 + d[4] * r2 ** 3
    xd = x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x)
    yd = y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y
    return fx * xd + cx, fy * yd + cy


def sample(image, mx, my, nearest=False):
    h, w = image.shape
    if nearest:
        xi, yi = np.rint(mx).astype(int), np.rint(my).astype(int)
        ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        out = np.zeros_like(mx)
        out[ok] = image[yi[ok], xi[ok]]
        return out, ok
    x0, y0 = np.floor(mx).astype(int), np.floor(my).astype(int)
    ok = (x0 >= 0) & (x0 < w - 1) & (y0 >= 0) & (y0 < h - 1)
    x0c, y0c = np.clip(x0, 0, w - 2), np.clip(y0, 0, h - 2)
    fx, fy = mx - x0c, my - y0c
    out = (image[y0c, x0c] * (1 - fx) * (1 - fy) + image[y0c, x0c + 1] * fx * (1 - fy) +
           image[y0c + 1, x0c] * (1 - fx) * fy + image[y0c + 1, x0c + 1] * fx * fy)
    return out, ok


def warp_error(ref_grey, ref_depth, src_grey, K, T_world_ref, T_world_src):
    fx, fy, cx, cy = K
    h, w = ref_grey.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    z = ref_depth
    valid = z > 0
    pts = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], axis=-1)[valid]
    T = np.linalg.inv(T_world_src) @ T_world_ref
    q = pts @ T[:3, :3].T + T[:3, 3]
    front = q[:, 2] > 1e-6
    px = fx * q[:, 0] / np.maximum(q[:, 2], 1e-6) + cx
    py = fy * q[:, 1] / np.maximum(q[:, 2], 1e-6) + cy
    warped, inside = sample(src_grey, px, py)
    ok = front & inside
    if ok.sum() < 1000:
        return float('nan')
    return float(np.mean(np.abs(warped[ok] - ref_grey[valid][ok])))


def models_for(kind):
    flip = np.diag([1.0, -1.0, 1.0, 1.0])
    if kind == 'fr1':
        return [('ROS default K, as recorded', ROS_K, None, False),
                ('calibrated K, as recorded', FR1_K, None, False),
                ('calibrated K, colour and depth undistorted', FR1_K, 'both', False),
                ('calibrated K, only colour undistorted', FR1_K, 'colour', False)]
    return [('fy -480 as given', ICL_K, None, False),
            ('fy +480', (ICL_K[0], -ICL_K[1], ICL_K[2], ICL_K[3]), None, False),
            ('fy +480, y axes flipped (the reader)', (ICL_K[0], -ICL_K[1], ICL_K[2], ICL_K[3]),
             None, flip)]


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('seq')
    p.add_argument('--models', choices=['fr1', 'icl'], required=True)
    p.add_argument('--pairs', default='100:115,200:215,300:320,400:415,500:520,600:615,700:715',
                   help='frame pairs ref:src (positions in the time-ordered frame list)')
    a = p.parse_args()
    frames, gt = frames_of(a.seq)
    models = models_for(a.models)
    print('pair ' + ' | '.join(m[0] for m in models) + ' | no warp')
    totals = np.zeros(len(models) + 1)
    n = 0
    for pair in a.pairs.split(','):
        i, j = (int(x) for x in pair.split(':'))
        if max(i, j) >= len(frames):
            continue
        (ti, ci, di), (tj, cj, _) = frames[i], frames[j]
        ref_g, src_g, ref_d = grey(ci), grey(cj), depth_m(di)
        Ti, Tj = pose_at(gt, ti), pose_at(gt, tj)
        row = []
        for _, K, undistort, flip in models:
            rg, sg, rd = ref_g, src_g, ref_d
            if undistort:
                mx, my = distort_maps(K, FR1_D, rg.shape[1], rg.shape[0])
                rg, _ = sample(ref_g, mx, my)
                sg, _ = sample(src_g, mx, my)
                if undistort == 'both':
                    rd, _ = sample(ref_d, mx, my, nearest=True)
            A, B = (Ti, Tj) if flip is False else (flip @ Ti @ flip, flip @ Tj @ flip)
            row.append(warp_error(rg, rd, sg, K, A, B))
        ok = ref_d > 0
        row.append(float(np.mean(np.abs(src_g[ok] - ref_g[ok]))))
        baseline = np.linalg.norm(Ti[:3, 3] - Tj[:3, 3])
        print(f'{i}->{j} ({baseline:.2f} m): ' + ' | '.join(f'{e:.2f}' for e in row))
        if all(math.isfinite(e) for e in row):
            totals += np.array(row)
            n += 1
    if n:
        print(f'mean over {n} pairs: ' + ' | '.join(f'{e:.2f}' for e in totals / n))
    return 0


if __name__ == '__main__':
    sys.exit(main())
