#!/usr/bin/env python3
"""Prequential depth error of `amvs adapt-bag` runs against time, one line per run.

Each run's summary.json ("prequential") scores every keyframe with the weights that inferred
it, so a run with adaptation on and one with --no-adapt over the same bag compare adapted
against not adapted without scoring a frame by weights adapted on it. The plot shows the
per-keyframe AbsRel (dots) and its running mean (line) against the bag's time, and marks where
an adapting run's serving weights changed. The table printed (and written with --table) gives
the first- and second-half AbsRel (pixels pooled) and the change of each run against the first.

  /usr/bin/python3 scripts/plot_prequential.py RUN_DIR [RUN_DIR ...] -o OUT.png
      [--labels A B ...] [--window 9] [--table OUT.md] [--title TEXT]
"""
import argparse
import json
import math
import os
import sys


def load(run):
    path = os.path.join(run, "summary.json") if os.path.isdir(run) else run
    try:
        with open(path) as f:
            s = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit(f"plot_prequential: cannot read {path}: {e}")
    p = s.get("prequential")
    if not isinstance(p, dict) or not p.get("curve"):
        sys.exit(f"plot_prequential: {path} has no prequential curve (was the bag recorded "
                 f"with its depth, amvs make-bag --with-depth? Runs before prequential "
                 f"scoring do not have one: rerun amvs adapt-bag)")
    return s, p


def running_mean(values, window):
    out = []
    for i in range(len(values)):
        part = [v for v in values[max(0, i - window + 1):i + 1] if v is not None]
        out.append(sum(part) / len(part) if part else math.nan)
    return out


def fmt(x, digits=4):
    return "n/a" if x is None else f"{x:.{digits}f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="adapt-bag output folders (or their summary.json)")
    ap.add_argument("-o", "--out", required=True, help="PNG to write")
    ap.add_argument("--labels", nargs="*", help="one label per run (default: folder names)")
    ap.add_argument("--window", type=int, default=9, help="keyframes in the running mean")
    ap.add_argument("--table", help="also write the table (Markdown) here")
    ap.add_argument("--title", default="Prequential depth error (each keyframe scored with "
                    "the weights that inferred it)")
    a = ap.parse_args()
    labels = a.labels or [os.path.basename(os.path.normpath(r)) for r in a.runs]
    if len(labels) != len(a.runs):
        sys.exit(f"plot_prequential: {len(a.runs)} runs but {len(labels)} labels")
    if a.window < 1:
        sys.exit("plot_prequential: --window must be at least 1")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.5))
    rows = []
    base_second = None
    t0 = None
    for run, label in zip(a.runs, labels):
        s, p = load(run)
        curve = p["curve"]
        if t0 is None:
            t0 = curve[0]["stamp"]
        t = [c["stamp"] - t0 for c in curve]
        e = [c["abs_rel"] for c in curve]
        line, = ax.plot(t, running_mean(e, a.window), lw=2,
                        label=f"{label} (running mean of {a.window})")
        ax.plot([x for x, v in zip(t, e) if v is not None], [v for v in e if v is not None],
                ".", color=line.get_color(), alpha=0.35, ms=4)
        changes = [t[i] for i in range(1, len(curve))
                   if curve[i]["weights_version"] != curve[i - 1]["weights_version"]]
        for x in changes:
            ax.axvline(x, color=line.get_color(), alpha=0.25, lw=0.8, ls="--")
        first, second = p["first_half"], p["second_half"]
        if base_second is None:
            base_second = second["abs_rel"]
        change = ("" if base_second in (None, 0) or second["abs_rel"] is None
                  else f"{100 * (second['abs_rel'] / base_second - 1):+.1f} %")
        rows.append((label, p["keyframes"], first["abs_rel"], second["abs_rel"],
                     second["delta_125"], second["coverage"], len(changes), change))
    if len(curve) > 1:
        mid = (curve[len(curve) // 2]["stamp"] - t0)
        ax.axvline(mid, color="k", alpha=0.4, lw=1)
        ax.text(mid, 0.98, " second half", transform=ax.get_xaxis_transform(), va="top",
                fontsize=8, alpha=0.6)
    ax.set_xlabel("time in the bag (s)")
    ax.set_ylabel("AbsRel of the published depth")
    ax.set_title(a.title, fontsize=10)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = a.out + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, a.out)

    lines = ["| run | keyframes scored | AbsRel 1st half | AbsRel 2nd half | delta < 1.25 2nd half "
             "| coverage 2nd half | weight changes | 2nd half vs first run |",
             "|---|---|---|---|---|---|---|---|"]
    for label, n, f1, f2, d2, c2, ch, change in rows:
        lines.append(f"| {label} | {n} | {fmt(f1)} | {fmt(f2)} | "
                     f"{'n/a' if d2 is None else f'{100 * d2:.1f} %'} | {100 * c2:.1f} % | "
                     f"{ch} | {change or '-'} |")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if a.table:
        with open(a.table + ".tmp", "w") as f:
            f.write(text)
        os.replace(a.table + ".tmp", a.table)
    print(f"plot: {a.out}")


if __name__ == "__main__":
    main()
