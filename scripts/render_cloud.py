#!/usr/bin/env python3
"""Renders a point cloud (PLY, binary or ASCII, with or without colour) to a PNG as seen from
one or more cameras: MVSNet cam files (`amvs infer` writes OUT/<scene>/cams/<id>_cam.txt), or
an automatic view from the cloud's own extent. Nearest point per pixel wins (z-buffer), with
splats of --point-size pixels; points without colour are shaded by depth.

  /usr/bin/python3 scripts/render_cloud.py CLOUD.ply OUT.png [--cam A_cam.txt --cam B_cam.txt]
      [--width 640 --height 480] [--point-size 2] [--title TEXT]

Without --cam: one view from the front of the cloud's principal axes and one from above.
"""
import argparse
import os
import sys

import numpy as np

PLY_TYPES = {'char': 'i1', 'uchar': 'u1', 'int8': 'i1', 'uint8': 'u1', 'short': 'i2',
             'ushort': 'u2', 'int16': 'i2', 'uint16': 'u2', 'int': 'i4', 'uint': 'u4',
             'int32': 'i4', 'uint32': 'u4', 'float': 'f4', 'float32': 'f4', 'double': 'f8',
             'float64': 'f8'}


def read_ply(path):
    """-> (points [n,3] float64, colours [n,3] uint8 or None)."""
    with open(path, 'rb') as f:
        if f.readline().strip() != b'ply':
            sys.exit('render_cloud: %s is not a PLY file' % path)
        fmt, n, props, in_vertex = None, 0, [], False
        while True:
            line = f.readline()
            if not line:
                sys.exit('render_cloud: %s: header without end_header' % path)
            words = line.decode('ascii', 'replace').split()
            if not words:
                continue
            if words[0] == 'format':
                fmt = words[1]
            elif words[0] == 'element':
                in_vertex = words[1] == 'vertex'
                if in_vertex:
                    n = int(words[2])
            elif words[0] == 'property' and in_vertex:
                if words[1] == 'list':
                    sys.exit('render_cloud: %s: list properties in vertices are not supported'
                             % path)
                props.append((words[2], PLY_TYPES[words[1]]))
            elif words[0] == 'end_header':
                break
        if fmt == 'ascii':
            data = np.loadtxt(f, max_rows=n, ndmin=2)
            table = {name: data[:, i] for i, (name, _) in enumerate(props)}
        else:
            endian = '<' if fmt == 'binary_little_endian' else '>'
            dtype = np.dtype([(name, endian + t) for name, t in props])
            arr = np.frombuffer(f.read(n * dtype.itemsize), dtype=dtype, count=n)
            table = {name: arr[name] for name, _ in props}
    pts = np.stack([table['x'], table['y'], table['z']], 1).astype(np.float64)
    cols = None
    if all(c in table for c in ('red', 'green', 'blue')):
        cols = np.stack([table['red'], table['green'], table['blue']], 1).astype(np.uint8)
    return pts, cols


def read_cam(path):
    """MVSNet cam file -> (T_cam_world 4x4, K 3x3)."""
    with open(path) as f:
        words = f.read().split()
    i = words.index('extrinsic')
    ext = np.array(words[i + 1:i + 17], dtype=np.float64).reshape(4, 4)
    j = words.index('intrinsic')
    k = np.array(words[j + 1:j + 10], dtype=np.float64).reshape(3, 3)
    return ext, k


def auto_cams(pts, width, height):
    """A front view and a view from above, looking at the cloud's centre."""
    c = np.median(pts, 0)
    q = pts - c
    _, _, vt = np.linalg.svd(q[np.random.default_rng(0).choice(len(q), min(len(q), 20000),
                                                               replace=False)],
                             full_matrices=False)
    radius = np.percentile(np.linalg.norm(q, axis=1), 95)
    cams = []
    for forward, up in ((vt[2], vt[1]), (-vt[1], vt[2])):
        eye = c - forward * radius * 2.5
        z = forward / np.linalg.norm(forward)
        x = np.cross(z, up)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        r = np.stack([x, y, z], 0)
        t = np.eye(4)
        t[:3, :3] = r
        t[:3, 3] = -r @ eye
        f = 0.5 * width / np.tan(np.radians(25))
        k = np.array([[f, 0, width / 2.0], [0, f, height / 2.0], [0, 0, 1]])
        cams.append((t, k))
    return cams


def render(pts, cols, t_cam_world, k, width, height, size):
    cam = pts @ t_cam_world[:3, :3].T + t_cam_world[:3, 3]
    z = cam[:, 2]
    front = z > 1e-6
    cam, z = cam[front], z[front]
    u = np.round(k[0, 0] * cam[:, 0] / z + k[0, 2]).astype(np.int64)
    v = np.round(k[1, 1] * cam[:, 1] / z + k[1, 2]).astype(np.int64)
    if cols is not None:
        c = cols[front].astype(np.float64) / 255.0
    else:
        import matplotlib
        matplotlib.use('Agg')
        from matplotlib import cm
        lo, hi = np.percentile(z, [2, 98]) if len(z) else (0, 1)
        c = cm.viridis(np.clip((z - lo) / max(hi - lo, 1e-9), 0, 1))[:, :3]
    image = np.ones((height, width, 3))
    zbuf = np.full((height, width), np.inf)
    order = np.argsort(-z)  # far first, near points overwrite
    u, v, z, c = u[order], v[order], z[order], c[order]
    r = size // 2
    for du in range(-r, size - r):
        for dv in range(-r, size - r):
            uu, vv = u + du, v + dv
            ok = (uu >= 0) & (uu < width) & (vv >= 0) & (vv < height)
            uu, vv, zz, cc = uu[ok], vv[ok], z[ok], c[ok]
            # later (nearer) writes win within one assignment
            nearer = zz < zbuf[vv, uu]
            image[vv[nearer], uu[nearer]] = cc[nearer]
            zbuf[vv[nearer], uu[nearer]] = zz[nearer]
    return image, int(np.isfinite(zbuf).sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('cloud')
    ap.add_argument('out')
    ap.add_argument('--cam', action='append', default=[], help='MVSNet cam file (repeatable)')
    ap.add_argument('--width', type=int, default=640)
    ap.add_argument('--height', type=int, default=480)
    ap.add_argument('--point-size', type=int, default=2)
    ap.add_argument('--title', default=None)
    args = ap.parse_args()
    pts, cols = read_ply(args.cloud)
    if len(pts) == 0:
        sys.exit('render_cloud: %s has no points' % args.cloud)
    if args.cam:
        cams = []
        for path in args.cam:
            t, k = read_cam(path)
            # cam files may be at another resolution than the picture: scale K to it
            sx = args.width / (2.0 * k[0, 2]) if k[0, 2] > 0 else 1.0
            sy = args.height / (2.0 * k[1, 2]) if k[1, 2] > 0 else 1.0
            k = k.copy()
            k[0] *= sx
            k[1] *= sy
            cams.append((t, k))
    else:
        cams = auto_cams(pts, args.width, args.height)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(cams), figsize=(6 * len(cams), 6 * args.height / args.width
                                                     + 0.6), squeeze=False)
    for ax, (t, k) in zip(axes[0], cams):
        image, covered = render(pts, cols, t, k, args.width, args.height, args.point_size)
        ax.imshow(image)
        ax.axis('off')
    fig.suptitle(args.title or '%s (%d points)' % (os.path.basename(args.cloud), len(pts)))
    fig.tight_layout()
    tmp = args.out + '.tmp.png'
    fig.savefig(tmp, dpi=80)
    os.replace(tmp, args.out)
    print('render_cloud: %d points, %d view(s) -> %s' % (len(pts), len(cams), args.out))


if __name__ == '__main__':
    main()
