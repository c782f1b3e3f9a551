#!/usr/bin/env python3
"""Learned inner rates of a meta-learning run (`amvs train --meta-learn-rates true`) as PNG.

    /usr/bin/python3 scripts/plot_inner_rates.py RUN_DIR [-o rates.png] [--print]

Reads RUN_DIR/inner_rates.csv (a row per logged step, a column per tensor) and draws every
tensor's rate against the step, on a log scale, coloured by the part of the network it belongs
to (feature net, cost regularisation, refinement, confidence net). The right panel gives the
last row per part: where the rates went. --print writes the per-part medians of the last row.
"""
import argparse
import csv
import math
import os
import statistics
import sys

PARTS = [("feature.", "feature net", "tab:blue"),
         ("cost_regularization.", "cost regularisation", "tab:orange"),
         ("refine.", "refinement", "tab:green"),
         ("confidence.", "confidence net (C_tau)", "tab:red")]


def part_of(name):
    for prefix, label, colour in PARTS:
        if name.startswith(prefix):
            return label, colour
    return "other", "tab:gray"


def read_rates(path):
    if not os.path.exists(path):
        sys.exit(f"{path}: no such file (a run writes it only with --meta-learn-rates true)")
    rows = {}
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if not header or header[0] != "step" or len(header) < 2:
            sys.exit(f"{path}: not an inner_rates.csv (its first column must be 'step', then "
                     "one column per tensor)")
        for line_number, row in enumerate(reader, start=2):
            if len(row) != len(header):
                continue  # a row cut off by a kill
            try:
                step = int(row[0])
                rates = [float(v) for v in row[1:]]
            except ValueError:
                sys.exit(f"{path}:{line_number}: not numbers")
            if not all(math.isfinite(r) and r > 0 for r in rates):
                sys.exit(f"{path}:{line_number}: a rate that is not a positive number")
            rows[step] = rates  # the last row of a step wins (resumed runs)
    if not rows:
        sys.exit(f"{path}: no rows yet")
    return header[1:], dict(sorted(rows.items()))


def last_by_part(names, rates):
    parts = {}
    for name, rate in zip(names, rates):
        parts.setdefault(part_of(name)[0], []).append(rate)
    return parts


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("-o", "--output", default=None,
                        help="PNG to write (default: RUN_DIR/inner_rates.png)")
    parser.add_argument("--print", action="store_true", dest="print_table",
                        help="print the per-part medians of the last row")
    args = parser.parse_args()
    names, rows = read_rates(os.path.join(args.run_dir, "inner_rates.csv"))
    steps = list(rows)
    last = rows[steps[-1]]
    parts = last_by_part(names, last)
    if args.print_table:
        first = rows[steps[0]]
        print(f"step {steps[-1]}: {len(names)} tensors, rates {min(last):.3g} .. {max(last):.3g}")
        for label, values in parts.items():
            print(f"  {label}: {len(values)} tensors, median {statistics.median(values):.3g}, "
                  f"range {min(values):.3g} .. {max(values):.3g}")
        print(f"  (step {steps[0]}: median {statistics.median(first):.3g})")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        sys.exit("plot_inner_rates.py needs matplotlib: sudo apt-get install python3-matplotlib, "
                 "and run it with /usr/bin/python3")
    fig, (ax, box) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [3, 1]})
    seen = set()
    for i, name in enumerate(names):
        label, colour = part_of(name)
        ax.plot(steps, [rows[s][i] for s in steps], color=colour, linewidth=0.7, alpha=0.6,
                label=None if label in seen else label)
        seen.add(label)
    ax.set_yscale("log")
    ax.set_xlabel("meta-iteration")
    ax.set_ylabel("inner rate")
    ax.set_title(f"{os.path.basename(os.path.normpath(args.run_dir))}: learned inner rates")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    labels = list(parts)
    box.boxplot([parts[l] for l in labels], vert=True)
    box.set_xticks(range(1, len(labels) + 1))
    box.set_xticklabels([l.split(" ")[0] for l in labels], rotation=30, fontsize=8)
    box.set_yscale("log")
    box.set_title(f"step {steps[-1]}")
    box.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    out = args.output or os.path.join(args.run_dir, "inner_rates.png")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
