#!/usr/bin/env python3
"""Reference point cloud of an RGB-D sequence (7-Scenes layout): back-projects the sensor depth
of a range of frames with the depth camera's K (camera-intrinsics.txt) and each frame's pose
(frame-NNNNNN.pose.txt, camera-to-world), keeps one point per voxel, and writes a binary PLY
(x, y, z as float32) for `amvs evaluate --cloud MAP --gt-cloud GT`.

  /usr/bin/python3 scripts/rgbd_gt_cloud.py SEQUENCE OUT.ply [--first 0] [--last 699]
      [--stride 5] [--pixel-stride 2] [--voxel 0.01] [--max-depth 4.0]

Depth PNGs are 16-bit millimetres; 0 and 65535 are invalid.
"""
import argparse
import os
import sys

import numpy as np
from PIL import Image


def read_k(path):
    k = np.loadtxt(path)
    if k.shape != (3, 3):
        sys.exit('rgbd_gt_cloud: %s is not a 3x3 matrix' % path)
    return k


def write_ply(path, points):
    tmp = path + '.tmp'
    with open(tmp, 'wb') as f:
        f.write(('ply\nformat binary_little_endian 1.0\nelement vertex %d\n'
                 'property float x\nproperty float y\nproperty float z\nend_header\n'
                 % len(points)).encode('ascii'))
        f.write(points.astype('<f4').tobytes())
    os.replace(tmp, path)


def first_per_voxel(points, voxel):
    """The first point of each occupied voxel."""
    keys = np.floor(points / voxel).astype(np.int64)
    _, index = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(index)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('sequence')
    ap.add_argument('out')
    ap.add_argument('--first', type=int, default=0)
    ap.add_argument('--last', type=int, default=-1, help='last frame (-1: the last there is)')
    ap.add_argument('--stride', type=int, default=5, help='every k-th frame')
    ap.add_argument('--pixel-stride', type=int, default=2, help='every k-th pixel per axis')
    ap.add_argument('--voxel', type=float, default=0.01, help='one point per voxel (m)')
    ap.add_argument('--max-depth', type=float, default=4.0, help='farther depth is left out (m)')
    args = ap.parse_args()
    seq = args.sequence
    k = read_k(os.path.join(seq, 'camera-intrinsics.txt'))
    frames = sorted(int(n[6:12]) for n in os.listdir(seq)
                    if n.startswith('frame-') and n.endswith('.depth.png'))
    if not frames:
        sys.exit('rgbd_gt_cloud: no frame-NNNNNN.depth.png in %s' % seq)
    last = frames[-1] if args.last < 0 else args.last
    frames = [f for f in frames if args.first <= f <= last][::args.stride]
    chunks = []
    s = args.pixel_stride
    for i, f in enumerate(frames):
        base = os.path.join(seq, 'frame-%06d' % f)
        depth = np.asarray(Image.open(base + '.depth.png'), dtype=np.float64)[::s, ::s]
        pose = np.loadtxt(base + '.pose.txt')
        h, w = depth.shape
        v, u = np.mgrid[0:h, 0:w]
        u, v = u * s, v * s
        valid = (depth > 0) & (depth < 65535) & (depth * 1e-3 < args.max_depth)
        z = depth[valid] * 1e-3
        x = (u[valid] - k[0, 2]) / k[0, 0] * z
        y = (v[valid] - k[1, 2]) / k[1, 1] * z
        cam = np.stack([x, y, z, np.ones_like(z)], 0)
        world = (pose @ cam)[:3].T
        chunks.append(first_per_voxel(world, args.voxel))
        if len(chunks) >= 20:
            chunks = [first_per_voxel(np.concatenate(chunks), args.voxel)]
        sys.stderr.write('\r  frame %d (%d/%d)' % (f, i + 1, len(frames)))
    sys.stderr.write('\n')
    points = first_per_voxel(np.concatenate(chunks), args.voxel)
    write_ply(args.out, points)
    print('rgbd_gt_cloud: %d points from %d frames (%d..%d, every %d), voxel %.3f m -> %s' % (
        len(points), len(frames), frames[0], frames[-1], args.stride, args.voxel, args.out))


if __name__ == '__main__':
    main()
