#!/usr/bin/env python3
"""The guard's decisions of `amvs adapt-bag` runs against the ground truth, one panel per run.

adapt-bag audits every guard check when the bag has depth (summary.json "guard_audit"): the
held-out photometric error of the candidate and of the serving weights (what the guard judges)
and their AbsRel on the same windows (what it should have judged), and the guard's error with
the ground-truth depth in place of the served one. Top: per decision, the candidate's relative
change of photometric error (x) against its relative change of AbsRel (y); a good guard accepts
(filled) only below the x axis. A revert (adaptation_revert_to_initial: the initial weights beat
the serving and the candidate weights) is drawn with the initial weights in the candidate's
place (triangles). Middle: the guard's error at the served depth and at the ground
truth per decision; where the ground truth scores higher, the error leads away from it.
Bottom (runs that record it): the consistency of each candidate's gain across the held-out
tiles (its paired t statistic, adaptation_min_gain_t: the dashed line) against its change of
AbsRel; a bar that separates the two signs is one that tells real gains from fitted noise.

  /usr/bin/python3 scripts/plot_guard_audit.py RUN_DIR [RUN_DIR ...] -o OUT.png [--labels A B ...]
      [--min-gain-t T]   (the bar to draw where a summary does not say it)
"""
import argparse
import json
import os
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--labels", nargs="*")
    ap.add_argument("--min-gain-t", type=float,
                    help="adaptation_min_gain_t to draw for runs whose summary lacks it")
    a = ap.parse_args()
    if a.labels and len(a.labels) != len(a.runs):
        sys.exit("plot_guard_audit: give one label per run")
    audits = []
    for run in a.runs:
        path = os.path.join(run, "summary.json") if os.path.isdir(run) else run
        try:
            with open(path) as f:
                g = json.load(f).get("guard_audit")
        except (OSError, ValueError) as e:
            sys.exit(f"plot_guard_audit: cannot read {path}: {e}")
        if not g or not g.get("list"):
            sys.exit(f"plot_guard_audit: {path} has no audited guard decision (the bag needs "
                     "depth, adaptation and the guard on, and every frame fed)")
        audits.append(g)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    with_t = any(x.get("gain_t") is not None for g in audits for x in g["list"])
    rows = 3 if with_t else 2
    fig, axes = plt.subplots(rows, len(audits), figsize=(4.2 * len(audits), 3.2 * rows),
                             squeeze=False)
    for i, (run, g) in enumerate(zip(a.runs, audits)):
        label = a.labels[i] if a.labels else os.path.basename(os.path.normpath(run))
        d = g["list"]
        # A revert sets the initial weights against the serving ones; other decisions the
        # candidate.
        def other(x, key):
            return x[key + ("_initial" if x.get("reverted") else "_candidate")]
        dx = [100 * (other(x, "photometric") / x["photometric_serving"] - 1) for x in d]
        dy = [100 * (other(x, "abs_rel") / x["abs_rel_serving"] - 1) for x in d]
        ax = axes[0][i]
        def kind_of(e):
            return "reverted" if e.get("reverted") else "accepted" if e["accepted"] else "rejected"
        kinds = (("accepted", "o", "C0", "accepted"), ("rejected", "x", "C3", "rejected"),
                 ("reverted", "^", "C2", "reverted to the initial weights"))
        for kind, marker, colour, legend in kinds:
            pts = [(x, y) for x, y, e in zip(dx, dy, d) if kind_of(e) == kind]
            if pts:
                ax.scatter(*zip(*pts), marker=marker, c=colour, label=legend)
        ax.axhline(0, color="k", lw=0.6)
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlabel("photometric error, candidate (or initial) vs serving (%)")
        ax.set_ylabel("AbsRel, candidate (or initial) vs serving (%)")
        ax.set_title(f"{label}: {g['accepted_worse']} of "
                     f"{g['accepted_worse'] + g['accepted_better']} accepted were worse",
                     fontsize=9)
        ax.legend(fontsize=8)
        ax = axes[1][i]
        steps = [x["step"] for x in d]
        ax.plot(steps, [x["photometric_serving"] for x in d], "o-", label="served depth")
        if all("photometric_ground_truth" in x for x in d):
            ax.plot(steps, [x["photometric_ground_truth"] for x in d], "s-",
                    label="ground-truth depth")
        ax.set_xlabel("adaptation step")
        ax.set_ylabel("held-out photometric error")
        ax.legend(fontsize=8)
        if with_t:
            ax = axes[2][i]
            for kind, marker, colour, legend in kinds[:2]:
                pts = [(e["gain_t"], 100 * (e["abs_rel_candidate"] / e["abs_rel_serving"] - 1))
                       for e in d if kind_of(e) == kind and e.get("gain_t") is not None]
                if pts:
                    ax.scatter(*zip(*pts), marker=marker, c=colour, label=legend)
            bar = g.get("min_gain_t", a.min_gain_t)
            if bar:
                ax.axvline(bar, color="k", ls="--", lw=0.8, label=f"min_gain_t {bar:g}")
            ax.axhline(0, color="k", lw=0.6)
            ax.set_xlabel("candidate's gain over its standard error (t, tiles)")
            ax.set_ylabel("AbsRel, candidate vs serving (%)")
            ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = a.out + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, a.out)
    for run, g in zip(a.runs, audits):
        lower = g.get("ground_truth_scores_lower")
        print(f"{run}: {g['decisions']} decisions, accepted {g['accepted_better']} better + "
              f"{g['accepted_worse']} worse, rejected {g['rejected_worse']} worse + "
              f"{g['rejected_better']} better"
              + (f", reverted {g['reverted_better']} better + {g['reverted_worse']} worse"
                 if "reverted_better" in g else "")
              + (f"; ground truth scores lower at {lower}" if lower is not None else ""))


if __name__ == "__main__":
    main()
