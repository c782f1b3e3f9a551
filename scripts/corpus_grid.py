#!/usr/bin/env python3
"""Picture grid of a rendered training corpus: colour and depth of sampled views, one row per
domain, optionally with a row of real frames to compare them with.

  /usr/bin/python3 scripts/corpus_grid.py output/corpus/train -o grid.png \
      [--real DIR ...] [--per-row 6] [--seed 0]

A corpus folder holds one folder per domain, each with scenes in the MVSNet layout that
`amvs render --format mvsnet` writes (images/, depths/*.pfm). --real takes folders of real
colour frames (7-Scenes' frame-*.color.jpg, TUM's rgb/*.png, or any *.jpg / *.png); they are
drawn only into the picture, nothing is copied.
"""
import argparse
import glob
import os
import random
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pfm_io import read_pfm  # noqa: E402


def corpus_rows(root, per_row, rng):
    rows = []
    for domain in sorted(os.listdir(root)):
        ddir = os.path.join(root, domain)
        if not os.path.isdir(ddir):
            continue
        scenes = sorted(d for d in glob.glob(os.path.join(ddir, "*")) if os.path.isdir(d))
        by_scene = [sorted(glob.glob(os.path.join(d, "images", "*.*"))) for d in scenes]
        by_scene = [v for v in by_scene if v]
        if not by_scene:
            continue
        # One view of each of per_row different scenes where there are enough of them.
        rng.shuffle(by_scene)
        picks = [rng.choice(by_scene[k % len(by_scene)]) for k in range(per_row)]
        cells = []
        for image_path in picks:
            scene = os.path.dirname(os.path.dirname(image_path))
            stem = os.path.splitext(os.path.basename(image_path))[0]
            depth_path = os.path.join(scene, "depths", stem + ".pfm")
            depth = read_pfm(depth_path) if os.path.exists(depth_path) else None
            cells.append((plt.imread(image_path), depth, os.path.basename(scene)))
        rows.append((domain, cells))
    return rows


def real_row(folder, per_row, rng):
    files = sorted(glob.glob(os.path.join(folder, "*.color.jpg")))
    files = files or sorted(glob.glob(os.path.join(folder, "rgb", "*.png")))
    files = files or sorted(glob.glob(os.path.join(folder, "*.jpg")) +
                            glob.glob(os.path.join(folder, "*.png")))
    if not files:
        sys.exit(f"corpus_grid.py: no colour frames in {folder}")
    picks = sorted(rng.sample(files, min(per_row, len(files))))
    return (os.path.basename(os.path.normpath(folder)), [(plt.imread(f), None, "") for f in picks])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("corpus", help="corpus split folder (one folder per domain)")
    ap.add_argument("-o", "--out", required=True, help="output PNG")
    ap.add_argument("--real", action="append", default=[], help="folder of real frames")
    ap.add_argument("--per-row", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    rows = corpus_rows(args.corpus, args.per_row, rng)
    if not rows:
        sys.exit(f"corpus_grid.py: no rendered views under {args.corpus}")
    rows += [real_row(r, args.per_row, rng) for r in args.real]
    # A rendered row shows colour over depth; a real row colour only.
    lines = sum(2 if any(c[1] is not None for c in cells) else 1 for _, cells in rows)
    fig, axes = plt.subplots(lines, args.per_row, figsize=(2.2 * args.per_row, 1.85 * lines),
                             squeeze=False)
    line = 0
    for name, cells in rows:
        has_depth = any(c[1] is not None for c in cells)
        for k in range(args.per_row):
            for j in range(2 if has_depth else 1):
                ax = axes[line + j][k]
                ax.axis("off")
                if k >= len(cells):
                    continue
                image, depth, scene = cells[k]
                if j == 0:
                    ax.imshow(image)
                    if k == 0:
                        ax.set_title(name, fontsize=8, loc="left")
                elif depth is not None:
                    valid = depth > 0
                    shown = np.where(valid, 1.0 / np.maximum(depth, 1e-6), np.nan)
                    ax.imshow(shown, cmap="turbo")
                    if valid.any():
                        ax.set_title(f"{depth[valid].min():.2f}-{depth[valid].max():.1f} m",
                                     fontsize=7)
        line += 2 if has_depth else 1
    fig.tight_layout(pad=0.3)
    fig.savefig(args.out, dpi=80)
    print(f"corpus_grid.py: {len(rows)} rows -> {args.out}")


if __name__ == "__main__":
    main()
