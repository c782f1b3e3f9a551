#!/usr/bin/env python3
"""The table of scripts/results_fixed_range.sh: one row per sequence, one column per weights.

Each cell is AbsRel / delta < 1.25 / coverage of OUT/LABEL/NAME/eval.json, then the views whose
median depth ratio (estimate over sensor, over the pixels with both) is beyond 1.2 ("far") or
under 1/1.2 ("near"), out of all views. The last row is the mean AbsRel over the sequences that
every column has, and the change of each column against the first. --plot PNG also draws the
AbsRel of every sequence as grouped bars, one colour per weights.

  /usr/bin/python3 scripts/fixed_range_table.py OUT LABEL [LABEL ...] [--plot PNG]
"""
import glob
import json
import os
import sys

import numpy as np

from pfm_io import read_pfm


def view_ratios(run):
    """Median estimate / sensor ratio of every view of a run folder (nearest resampling of the
    ground truth to the estimate's grid, as amvs evaluate does by default)."""
    ratios = []
    for est_path in sorted(glob.glob(os.path.join(run, "*", "depth_est", "*.pfm"))):
        gt_path = est_path.replace(os.sep + "depth_est" + os.sep, os.sep + "depth_gt" + os.sep)
        if not os.path.exists(gt_path):
            continue
        est, gt = read_pfm(est_path), read_pfm(gt_path)
        rows = (np.arange(est.shape[0]) * gt.shape[0]) // est.shape[0]
        cols = (np.arange(est.shape[1]) * gt.shape[1]) // est.shape[1]
        gt = gt[rows][:, cols]
        ok = (gt > 0) & (est > 0) & np.isfinite(gt) & np.isfinite(est)
        if ok.sum() > 0:
            ratios.append(float(np.median(est[ok] / gt[ok])))
    return ratios


def cell(run):
    path = os.path.join(run, "eval.json")
    if not os.path.exists(path):
        return None, "-"
    with open(path) as f:
        depth = json.load(f)["depth"]
    ratios = view_ratios(run)
    far = sum(r > 1.2 for r in ratios)
    near = sum(r < 1 / 1.2 for r in ratios)
    text = (f"{depth['abs_rel']:.3f} / {100 * depth['delta_1.25']:.1f} % / "
            f"{100 * depth['coverage']:.0f} %; far {far}, near {near} of {len(ratios)}")
    return depth["abs_rel"], text


def plot(path, names, labels, values):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(names) * (1 + 0.15 * len(labels))), 4))
    width = 0.8 / len(labels)
    for i, label in enumerate(labels):
        xs = [k + (i - (len(labels) - 1) / 2) * width for k in range(len(names))]
        ys = [values[n][i] if values[n][i] is not None else float("nan") for n in names]
        ax.bar(xs, ys, width, label=label)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names)
    ax.set_ylabel("AbsRel (sensor depth)")
    ax.set_title("Fixed range: N = 4, D = 64 (scripts/results_fixed_range.sh)")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    args = sys.argv[1:]
    png = None
    if "--plot" in args:
        i = args.index("--plot")
        if i + 1 >= len(args):
            sys.exit("--plot needs a file name")
        png = args[i + 1]
        del args[i:i + 2]
    if len(args) < 2:
        sys.exit(__doc__)
    out, labels = args[0], args[1:]
    names = sorted({os.path.basename(p) for label in labels
                    for p in glob.glob(os.path.join(out, label, "*")) if os.path.isdir(p)})
    print("| sequence | " + " | ".join(labels) + " |")
    print("|---|" + "---|" * len(labels))
    values = {}
    for name in names:
        cells = [cell(os.path.join(out, label, name)) for label in labels]
        values[name] = [c[0] for c in cells]
        print(f"| {name} | " + " | ".join(c[1] for c in cells) + " |")
    common = [n for n in names if all(v is not None for v in values[n])]
    if common:
        means = [float(np.mean([values[n][i] for n in common])) for i in range(len(labels))]
        parts = [f"{means[0]:.3f}"] + [
            f"{m:.3f} ({100 * (m / means[0] - 1):+.1f} %)" for m in means[1:]]
        print(f"| mean AbsRel ({len(common)} sequences) | " + " | ".join(parts) + " |")
    if png:
        plot(png, names, labels, values)


if __name__ == "__main__":
    main()
