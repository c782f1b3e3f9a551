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


def fmt(m, s, digits=4):
    if m is None:
        return "n/a"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("out", help="the ablation output folder")
    p.add_argument("--seeds", nargs="+", default=["1", "2"])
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
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
