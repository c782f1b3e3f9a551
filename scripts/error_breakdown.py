#!/usr/bin/env python3
"""Where the depth error of an `amvs adapt-bag` run is: by image texture and by true depth.

Reads a run folder's depth/<keyframe>.pfm (served depth), depth_gt/<keyframe>.pfm (the ground
truth it was scored against, on the same grid; bags with a depth topic) and images/<keyframe>.png
(the reference image; runs without --no-images, or --images of another run over the same bag).
Every pixel with both depths > 0 is scored, as keyframes.csv scores them (pixels pooled over the
keyframes, or over one half with --half).

Texture is the largest grey-level step (0..255) between neighbouring pixels of the image, within
a depth pixel and the depth pixels around it (5x5): where it is small, no photometric loss can
tell one depth from another.

  /usr/bin/python3 scripts/error_breakdown.py RUN [RUN ...] [--labels A B ...] [--half second]
      [--plot OUT.png] [--keyframes 5,15,25] [--images OTHER_RUN/images]

With several runs, the bands of each are printed side by side with the change against the first
(e.g. no adaptation, then adapted). --plot draws the bands of every run and, for the keyframes
given (default: 4 spread over the run), the image, the depth, the ground truth and the relative
error of the first run.
"""
import argparse
import csv
import os
import sys

import numpy as np

from pfm_io import read_pfm

TEXTURE_BANDS = [0, 4, 8, 16, 32, 64, 1e9]  # grey levels
DEPTH_BANDS = [0, 1, 1.5, 2, 3, 5, 1e9]  # metres


def read_grey(path):
    import matplotlib.image as mpimg

    img = mpimg.imread(path)  # PNG: floats in 0..1
    if img.ndim == 3:
        img = img[..., :3].mean(axis=2)
    return img.astype(np.float64) * 255.0


def texture_on_grid(grey, shape):
    """Largest step between neighbouring pixels of `grey` inside each cell of the depth grid
    and the 2 cells around it in every direction (5x5 cells)."""
    step = np.zeros_like(grey)
    step[:, :-1] = np.abs(np.diff(grey, axis=1))
    step[:-1, :] = np.maximum(step[:-1, :], np.abs(np.diff(grey, axis=0)))
    h, w = shape
    ys = np.linspace(0, grey.shape[0], h + 1).astype(int)
    xs = np.linspace(0, grey.shape[1], w + 1).astype(int)
    cell = np.maximum.reduceat(np.maximum.reduceat(step, ys[:-1], axis=0), xs[:-1], axis=1)
    padded = np.pad(cell, 2, mode="edge")
    out = np.zeros_like(cell)
    for dy in range(5):
        for dx in range(5):
            out = np.maximum(out, padded[dy:dy + h, dx:dx + w])
    return out


def keyframes(run, half):
    path = os.path.join(run, "keyframes.csv")
    try:
        with open(path, newline="") as f:
            # Scored keyframes as summary.json's prequential halves count them: every keyframe
            # with ground truth, also those withheld for lack of parallax (no depth to score).
            rows = [r for r in csv.DictReader(f) if r.get("gt_pixels")]
    except OSError as e:
        sys.exit(f"error_breakdown: cannot read {path}: {e}")
    ids = [int(r["keyframe"]) for r in rows]
    if not ids:
        sys.exit(f"error_breakdown: {path} has no scored keyframe (was the bag made with "
                 f"--with-depth?)")
    if half == "first":
        ids = ids[:len(ids) // 2]
    elif half == "second":
        ids = ids[len(ids) // 2:]
    return ids


def load_run(run, half, images=None):
    gt_dir = os.path.join(run, "depth_gt")
    img_dir = images or os.path.join(run, "images")
    if not os.path.isdir(gt_dir):
        sys.exit(f"error_breakdown: {run} has no depth_gt/ (runs of amvs adapt-bag on a bag with "
                 f"a depth topic write it; rerun with this version)")
    if not os.path.isdir(img_dir):
        sys.exit(f"error_breakdown: {img_dir} is not a folder (rerun amvs adapt-bag without "
                 f"--no-images, or pass --images RUN/images of another run over the same bag)"
                 if images else f"error_breakdown: {run} has no images/ (rerun amvs adapt-bag "
                 f"without --no-images, or pass --images RUN/images of another run over the "
                 f"same bag)")
    err, tex, gtd, per_kf = [], [], [], {}
    for k in keyframes(run, half):
        name = f"{k:06d}"
        try:
            d = read_pfm(os.path.join(run, "depth", name + ".pfm")).astype(np.float64)
            g = read_pfm(os.path.join(gt_dir, name + ".pfm")).astype(np.float64)
            grey = read_grey(os.path.join(img_dir, name + ".png"))
        except (OSError, ValueError) as e:
            sys.exit(f"error_breakdown: keyframe {name} of {run}: {e}")
        if d.shape != g.shape:
            sys.exit(f"error_breakdown: keyframe {name} of {run}: depth {d.shape} and ground "
                     f"truth {g.shape} differ")
        t = texture_on_grid(grey, d.shape)
        valid = (d > 0) & (g > 0) & np.isfinite(d)
        e = np.abs(d - g) / np.where(g > 0, g, 1)
        err.append(e[valid])
        tex.append(t[valid])
        gtd.append(g[valid])
        per_kf[k] = (d, g, e, valid)
    err = np.concatenate(err)
    if err.size == 0:
        sys.exit(f"error_breakdown: no keyframe of {run} ({half}) has depth where its ground "
                 f"truth is (all withheld?)")
    return err, np.concatenate(tex), np.concatenate(gtd), per_kf


def bands(values, edges, err):
    total = err.sum()
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (values >= lo) & (values < hi)
        n = int(m.sum())
        out.append((lo, hi, m.mean() if values.size else 0.0,
                    err[m].mean() if n else float("nan"), err[m].sum() / total if total else 0.0))
    return out


def band_name(lo, hi, unit):
    return f">= {lo:g} {unit}" if hi >= 1e8 else f"{lo:g}-{hi:g} {unit}"


def print_table(title, edges, unit, runs, labels, key):
    print(f"\n{title}")
    head = f"{'band':>14}"
    for label in labels:
        head += f" | {label[:22]:>22} (pixels, AbsRel, error share)"
    print(head)
    base = bands(key(runs[0]), edges, runs[0][0])
    for i, (lo, hi, *_) in enumerate(base):
        line = f"{band_name(lo, hi, unit):>14}"
        for j, r in enumerate(runs):
            b = bands(key(r), edges, r[0])[i]
            change = ""
            if j > 0 and base[i][3] == base[i][3] and base[i][3] > 0:
                change = f" ({100 * (b[3] / base[i][3] - 1):+.1f} %)"
            line += f" | {100 * b[2]:5.1f} % {b[3]:7.4f}{change:>10} {100 * b[4]:5.1f} %"
        print(line)


def plot(path, runs, labels, kf_ids):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = runs[0]
    ids = [k for k in kf_ids if k in first[3]]
    rows = 1 + len(ids)
    fig, axes = plt.subplots(rows, 4, figsize=(15, 3.2 * rows), squeeze=False)
    for col, (edges, unit, key, title) in enumerate(
            [(TEXTURE_BANDS, "grey", lambda r: r[1], "AbsRel by texture"),
             (DEPTH_BANDS, "m", lambda r: r[2], "AbsRel by true depth")]):
        ax = axes[0, 2 * col]
        width = 0.8 / len(runs)
        for j, (r, label) in enumerate(zip(runs, labels)):
            b = bands(key(r), edges, r[0])
            ax.bar(np.arange(len(b)) + j * width, [v[3] for v in b], width, label=label)
        ax.set_xticks(np.arange(len(edges) - 1) + 0.4 - width / 2)
        ax.set_xticklabels([band_name(lo, hi, unit) for lo, hi in zip(edges[:-1], edges[1:])],
                           rotation=30, fontsize=7)
        ax.set_title(title)
        ax.legend(fontsize=7)
        ax = axes[0, 2 * col + 1]
        b = bands(key(first), edges, first[0])
        ax.bar(np.arange(len(b)), [100 * v[2] for v in b], 0.4, label="pixels %")
        ax.bar(np.arange(len(b)) + 0.4, [100 * v[4] for v in b], 0.4, label="share of error %")
        ax.set_xticks(np.arange(len(b)) + 0.2)
        ax.set_xticklabels([band_name(lo, hi, unit) for lo, hi in zip(edges[:-1], edges[1:])],
                           rotation=30, fontsize=7)
        ax.set_title(f"{labels[0]}: pixels and error by band")
        ax.legend(fontsize=7)
    run0 = first[4]  # the images folder of the first run
    for i, k in enumerate(ids, start=1):
        d, g, e, valid = first[3][k]
        import matplotlib.image as mpimg

        axes[i, 0].imshow(mpimg.imread(os.path.join(run0, f"{k:06d}.png")))
        axes[i, 0].set_title(f"keyframe {k}")
        hi = np.percentile(g[g > 0], 98) if (g > 0).any() else 1
        axes[i, 1].imshow(np.where(d > 0, d, np.nan), vmin=0, vmax=hi, cmap="turbo")
        axes[i, 1].set_title("depth (m)")
        im = axes[i, 2].imshow(np.where(g > 0, g, np.nan), vmin=0, vmax=hi, cmap="turbo")
        axes[i, 2].set_title("ground truth (m)")
        fig.colorbar(im, ax=axes[i, 2], fraction=0.04)
        signed = np.where(valid, (d - g) / np.where(g > 0, g, 1), np.nan)
        im = axes[i, 3].imshow(signed, vmin=-0.5, vmax=0.5, cmap="bwr")
        axes[i, 3].set_title("relative error (blue: too near)")
        fig.colorbar(im, ax=axes[i, 3], fraction=0.04)
        for a in axes[i]:
            a.set_xticks([])
            a.set_yticks([])
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=70)
    os.replace(tmp, path)
    print(f"\nwrote {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="amvs adapt-bag output folders")
    ap.add_argument("--labels", nargs="+", help="one label per run (default: folder names)")
    ap.add_argument("--half", choices=["all", "first", "second"], default="all",
                    help="score all keyframes or one half of them (prequential halves)")
    ap.add_argument("--plot", help="write a PNG of the bands and of some keyframes")
    ap.add_argument("--keyframes", help="keyframe ids to draw, comma-separated")
    ap.add_argument("--images", help="reference images for every run (default: each run's "
                    "images/); runs over the same bag share them")
    a = ap.parse_args()
    labels = a.labels or [os.path.basename(os.path.normpath(r)) for r in a.runs]
    if len(labels) != len(a.runs):
        sys.exit(f"error_breakdown: {len(a.runs)} runs but {len(labels)} labels")
    runs = [load_run(r, a.half, a.images) + (a.images or os.path.join(r, "images"),)
            for r in a.runs]
    for r, label in zip(runs, labels):
        print(f"{label}: AbsRel {r[0].mean():.4f} over {r[0].size} pixels of {len(r[3])} "
              f"keyframes ({a.half})")
    print_table("By texture (largest grey-level step near the pixel, 0..255):", TEXTURE_BANDS,
                "grey", runs, labels, lambda r: r[1])
    print_table("By true depth:", DEPTH_BANDS, "m", runs, labels, lambda r: r[2])
    if a.plot:
        ids = sorted(runs[0][3])
        if a.keyframes:
            try:
                kf = [int(v) for v in a.keyframes.split(",")]
            except ValueError:
                sys.exit(f"error_breakdown: --keyframes {a.keyframes!r}: give ids like 5,15,25")
        else:
            kf = [ids[int(i)] for i in np.linspace(0, len(ids) - 1, 4)]
        plot(a.plot, runs, labels, kf)


if __name__ == "__main__":
    main()
