#!/usr/bin/env python3
"""Loss and validation curves of an `amvs train` run as PNG (Debian's python3-matplotlib).

    /usr/bin/python3 scripts/plot_training.py RUN_DIR [RUN_DIR ...] [-o curves.png]

Reads RUN_DIR/train.csv (per step) and RUN_DIR/val.csv (per validation), and where it exists
RUN_DIR/val_sources.csv (each validation dataset on its own: dashed AbsRel curves beside the
pooled one, e.g. real held-out segments beside the rendered scenes). Several runs are drawn
into the same axes, labelled by folder name. Rows repeated after a resume keep their last value.
RUN_DIR@N shifts a run by N steps (a run that continued another: sup@0 meta@750).
"""
import argparse
import csv
import math
import os
import sys

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    sys.exit("plot_training.py needs matplotlib: sudo apt-get install python3-matplotlib, and run "
             "it with /usr/bin/python3")


def read_csv(path):
    if not os.path.exists(path):
        return {}
    rows = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                rows[int(row["step"])] = row  # the last row of a step wins (resumed runs)
            except (KeyError, ValueError):
                sys.exit(f"{path}: not an amvs train log (no integer 'step' column)")
    return dict(sorted(rows.items()))


def series(rows, column):
    xs, ys = [], []
    for step, row in rows.items():
        v = row.get(column, "")
        if v in ("", None):
            continue
        y = float(v)
        if math.isfinite(y):
            xs.append(step)
            ys.append(y)
    return xs, ys


def read_sources(path):
    """{source: {step: abs_rel}} from val_sources.csv; the last row of a step wins."""
    out = {}
    if not os.path.exists(path):
        return out
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                value = float(row["abs_rel"])
                out.setdefault(row["source"], {})[int(row["step"])] = value
            except (KeyError, ValueError):
                continue
    return {k: dict(sorted(v.items())) for k, v in out.items()}


def smooth(ys, n):
    if n <= 1 or len(ys) < n:
        return ys
    out, acc = [], 0.0
    for i, y in enumerate(ys):
        acc += y
        if i >= n:
            acc -= ys[i - n]
        out.append(acc / min(i + 1, n))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", help="amvs train output folders")
    p.add_argument("-o", "--output", help="PNG path (default RUN_DIR/curves.png of the first run)")
    p.add_argument("--smooth", type=int, default=20, help="moving-average window of the losses")
    a = p.parse_args()
    out = a.output or os.path.join(a.runs[0].partition("@")[0], "curves.png")
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    (ax_loss, ax_self), (ax_absrel, ax_within) = axes
    drew = False
    for spec in a.runs:
        run, _, shift = spec.partition("@")
        shift = int(shift) if shift else 0
        label = os.path.basename(os.path.normpath(run))
        train = {k + shift: v for k, v in read_csv(os.path.join(run, "train.csv")).items()}
        val = {k + shift: v for k, v in read_csv(os.path.join(run, "val.csv")).items()}
        if not train and not val:
            print(f"{run}: no train.csv or val.csv, skipped", file=sys.stderr)
            continue
        drew = True
        x, y = series(train, "sup")
        if y:
            ax_loss.plot(x, smooth(y, a.smooth), label=f"{label} L_sup (train)")
        x, y = series(train, "self")
        if y:
            ax_self.plot(x, smooth(y, a.smooth), label=f"{label} L_self (train)")
        x, y = series(val, "sup")
        if y:
            ax_loss.plot(x, y, "o-", label=f"{label} L_sup (val)")
        x, y = series(val, "self")
        if y:
            ax_self.plot(x, y, "o-", label=f"{label} L_self (val)")
        x, y = series(val, "abs_rel")
        if y:
            ax_absrel.plot(x, y, "o-", label=f"{label} (all validation)")
        for source, points in read_sources(os.path.join(run, "val_sources.csv")).items():
            xs = [k + shift for k in points if math.isfinite(points[k])]
            ys = [points[k] for k in points if math.isfinite(points[k])]
            if ys:
                ax_absrel.plot(xs, ys, "s--", markersize=3, label=f"{label} {source}")
        for col in (val[next(iter(val))].keys() if val else []):
            if col.startswith("within_") or col == "delta_1.25":
                x, y = series(val, col)
                ax_within.plot(x, [100 * v for v in y], "o-", label=f"{label} {col}")
    if not drew:
        sys.exit("nothing to plot: give amvs train output folders")
    for ax, title, ylabel in ((ax_loss, "supervised loss", "L_sup (data units)"),
                              (ax_self, "self-supervised loss", "L_self"),
                              (ax_absrel, "validation AbsRel", "AbsRel"),
                              (ax_within, "validation accuracy", "% of pixels")):
        ax.set_title(title)
        ax.set_xlabel("step")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = out + ".tmp.png"
    fig.savefig(tmp, dpi=100)
    os.replace(tmp, out)
    print(out)


if __name__ == "__main__":
    main()
