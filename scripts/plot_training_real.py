#!/usr/bin/env python3
"""Error against training passes: the rendered validation of a training run next to real
sequences scored at its snapshots (scripts/results_depth.sh outputs), so that one sees whether
more passes still pay where it matters.

  /usr/bin/python3 scripts/plot_training_real.py RUN_DIR STEP=RESULTS_DIR [STEP=RESULTS_DIR ...]
      -o OUT.png [--baseline RESULTS_DIR] [--table OUT.md]

RUN_DIR holds val.csv (amvs train); each RESULTS_DIR holds the runs of scripts/results_depth.sh
(7scenes_test/, tum/, ... with summary.json) for the snapshot taken at STEP. --baseline adds
the same sequences for other weights (e.g. the previous default) as dashed lines.
"""
import argparse
import csv
import json
import os
import sys

SEQUENCES = [("7scenes_test", "7-Scenes 700..999"), ("7scenes_map", "7-Scenes 0..699"),
             ("tum", "TUM fr3/teddy excerpt"), ("demo", "demo (warehouse-aisle)")]


def abs_rel(results_dir, run):
    p = os.path.join(results_dir, run, "summary.json")
    if not os.path.exists(p):
        return None
    try:
        m = json.load(open(p)).get("depth_metrics") or {}
    except ValueError as e:
        sys.exit(f"plot_training_real: {p}: {e}")
    return m.get("abs_rel")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="training run folder (val.csv)")
    ap.add_argument("snapshots", nargs="+", help="STEP=RESULTS_DIR")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--baseline", help="results_depth.sh folder of other weights")
    ap.add_argument("--baseline-label", default="previous default weights")
    ap.add_argument("--table", help="also write the table (Markdown)")
    a = ap.parse_args()

    val_path = os.path.join(a.run, "val.csv")
    try:
        val = {}
        for r in csv.DictReader(open(val_path)):
            val[int(r["step"])] = float(r["abs_rel"])
    except (OSError, KeyError, ValueError) as e:
        sys.exit(f"plot_training_real: cannot read {val_path}: {e}")
    snaps = []
    for s in a.snapshots:
        step, sep, d = s.partition("=")
        if not sep or not step.isdigit() or not os.path.isdir(d):
            sys.exit(f"plot_training_real: '{s}' is not STEP=RESULTS_DIR with an existing folder")
        snaps.append((int(step), d))
    snaps.sort()

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 4.5))
    steps = sorted(val)
    ax.plot(steps, [val[s] for s in steps], "k-", lw=2, label="rendered validation (64 samples)")
    rows = []
    for run, label in SEQUENCES:
        pts = [(s, abs_rel(d, run)) for s, d in snaps]
        pts = [(s, v) for s, v in pts if v is not None]
        if not pts:
            continue
        line, = ax.plot([s for s, _ in pts], [v for _, v in pts], "o-", label=label)
        base = abs_rel(a.baseline, run) if a.baseline else None
        if base is not None:
            ax.axhline(base, color=line.get_color(), ls="--", alpha=0.6, lw=1)
        rows.append((label, pts, base))
    if a.baseline:
        ax.plot([], [], "k--", alpha=0.6, lw=1, label=a.baseline_label + " (dashed)")
    ax.set_xlabel("training step (forward/backward passes)")
    ax.set_ylabel("AbsRel")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Depth error against training passes: rendered validation vs real sequences",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(a.out + ".tmp.png", dpi=110)
    os.replace(a.out + ".tmp.png", a.out)

    head = ["| step | rendered validation |"] + [f" {label} |" for label, _, _ in rows]
    lines = ["".join(head), "|---|---|" + "---|" * len(rows)]
    for s, _ in snaps:
        cells = [f"| {s} | {val[s]:.3f} |" if s in val else f"| {s} | |"]
        for _, pts, _ in rows:
            v = dict(pts).get(s)
            cells.append(f" {v:.3f} |" if v is not None else " |")
        lines.append("".join(cells))
    if a.baseline:
        lines.append(f"| {a.baseline_label} | |" +
                     "".join(f" {b:.3f} |" if b is not None else " |" for _, _, b in rows))
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if a.table:
        with open(a.table + ".tmp", "w") as f:
            f.write(text)
        os.replace(a.table + ".tmp", a.table)
    print(f"plot: {a.out}")


if __name__ == "__main__":
    main()
