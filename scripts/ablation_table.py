#!/usr/bin/env python3
"""Markdown table of an ablation run (scripts/ablation.sh): mean and spread over seeds of the
target-domain evaluation after fine-tuning, and AbsRel before fine-tuning."""
import argparse
import json
import math
import os
import sys

ROWS = [
    ("Self (target only)", "self_only"),
    ("Self PT + Self FT", "self_ft"),
    ("Sup PT + Self FT", "sup_ft"),
    ("Meta PT w/o conf. mask + Self FT", "meta_nomask_ft"),
    ("Meta PT + Self FT", "meta_ft"),
]
METRICS = [("AbsRel", "abs_rel", 1, False), ("MAE", "mae", 1, False), ("RMSE", "rmse", 1, False),
           ("d<1.25 %", "delta_1.25", 100, True)]


def mean_std(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    if not values:
        return None, None
    m = sum(values) / len(values)
    s = math.sqrt(sum((v - m) ** 2 for v in values) / (len(values) - 1)) if len(values) > 1 else 0.0
    return m, s


def cloud_metrics(out, seed, key):
    """Mean over the evaluation scans of scripts/ablation_clouds.sh's results, or None."""
    folder = os.path.join(out, f"seed{seed}", key, "clouds")
    if not os.path.exists(os.path.join(folder, "done")):
        return None
    rows = []
    for name in sorted(os.listdir(folder)):
        if name.endswith(".json"):
            with open(os.path.join(folder, name)) as f:
                rows.append(json.load(f)["cloud"])
    if not rows:
        return None
    out_row = {k: sum(r[k] for r in rows) / len(rows) for k in ("accuracy", "completeness", "overall")}
    for i, t in enumerate(rows[0]["thresholds"]):
        out_row[f"F@{t['threshold']}"] = sum(r["thresholds"][i]["fscore"] for r in rows) / len(rows)
    return out_row


def fmt(m, s, digits=4):
    if m is None:
        return "n/a"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("out", help="the ablation output folder")
    p.add_argument("--seeds", nargs="+", default=["1", "2"])
    p.add_argument("--plot", metavar="PNG",
                   help="also draw target AbsRel before and after fine-tuning per row (PNG)")
    p.add_argument("--title", help="the plot's title (default: the folder's name)")
    p.add_argument("--extra-row", nargs=3, action="append", default=[],
                   metavar=("LABEL", "OUT", "KEY"),
                   help="add a row from another ablation folder to the plot, e.g. "
                        "'Meta PT k=1 + Self FT' output/ablation_k1 meta_ft")
    a = p.parse_args()
    summaries = {}
    thresholds = None
    for _, key in ROWS:
        for seed in a.seeds:
            path = os.path.join(a.out, f"seed{seed}", key, "summary.json")
            if not os.path.exists(path):
                continue
            with open(path) as f:
                summaries.setdefault(key, []).append(json.load(f))
            if thresholds is None:
                thresholds = sorted(k for k in summaries[key][-1]["last_validation"]
                                    if k.startswith("within_"))
    if not summaries:
        sys.exit(f"no summary.json under {a.out}/seed*/: run scripts/ablation.sh first")
    thresholds = thresholds or []
    cols = [m[0] for m in METRICS] + [f"<{t[7:]} %" for t in thresholds] + ["AbsRel before FT",
                                                                         "seeds"]
    clouds = {key: [cloud_metrics(a.out, seed, key) for seed in a.seeds] for _, key in ROWS}
    cloud_cols = []
    for rows in clouds.values():
        for r in rows:
            if r and not cloud_cols:
                cloud_cols = list(r.keys())
    cols += [f"{c} (cm)" if not c.startswith("F@") else f"F-score {c[2:]} m %" for c in cloud_cols]
    print("| Row | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for label, key in ROWS:
        runs = summaries.get(key, [])
        cells = []
        for _, field, scale, _ in METRICS:
            m, s = mean_std([r["last_validation"].get(field) for r in runs])
            cells.append(fmt(None if m is None else m * scale, None if s is None else s * scale,
                             2 if scale == 100 else 4))
        for t in thresholds:
            m, s = mean_std([r["last_validation"].get(t) for r in runs])
            cells.append(fmt(None if m is None else 100 * m, None if s is None else 100 * s, 2))
        if key == "self_only":
            cells.append("(random init)")
        else:
            m, s = mean_std([r["first_validation"].get("abs_rel") for r in runs])
            cells.append(fmt(m, s))
        cells.append(str(len(runs)))
        for c in cloud_cols:
            vals = [r[c] for r in clouds[key] if r]
            m, s = mean_std(vals)
            scale = 100
            cells.append(fmt(None if m is None else m * scale, None if s is None else s * scale, 2))
        print(f"| {label} | " + " | ".join(cells) + " |")
    if a.plot:
        plot(a, summaries)


def plot(a, summaries):
    """Bars: mean target AbsRel before and after fine-tuning per row, a dot per seed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [(label, summaries.get(key, [])) for label, key in ROWS]
    for label, out, key in a.extra_row:
        runs = []
        for seed in a.seeds:
            path = os.path.join(out, f"seed{seed}", key, "summary.json")
            if os.path.exists(path):
                with open(path) as f:
                    runs.append(json.load(f))
        if not runs:
            sys.exit(f"--extra-row {label!r}: no {out}/seed*/{key}/summary.json")
        rows.append((label, runs))
    rows = [(label, runs) for label, runs in rows if runs]
    fig, ax = plt.subplots(figsize=(1.6 * len(rows) + 2, 4.2))
    width = 0.38
    for i, (label, runs) in enumerate(rows):
        for j, (field, colour, name) in enumerate((("first_validation", "#9ab", "before fine-tuning"),
                                                   ("last_validation", "#258", "after fine-tuning"))):
            vals = [r[field]["abs_rel"] for r in runs]
            m, s = mean_std(vals)
            x = i + (j - 0.5) * width
            ax.bar(x, m, width, yerr=s, color=colour, capsize=3, label=name if i == 0 else None)
            ax.plot([x] * len(vals), vals, "k.", markersize=5)
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([label.replace(" + ", "\n+ ") for label, _ in rows], fontsize=8)
    ax.set_ylabel("target AbsRel (lower is better)")
    title = a.title or os.path.basename(os.path.normpath(a.out))
    ax.set_title(f"{title}: mean of seeds {', '.join(a.seeds)}, dots = single seeds", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = a.plot + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, a.plot)  # written atomically
    print(f"wrote {a.plot}", file=sys.stderr)


if __name__ == "__main__":
    main()
