#!/usr/bin/env python3
"""Sums a Chrome trace of LibTorch's profiler (`amvs bench --trace FILE`) by operator: total and
self time (time not spent in operators nested inside), calls, largest first.

    /usr/bin/python3 scripts/trace_summary.py FILE [--top N]
"""
import argparse
import collections
import json
import sys


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trace")
    p.add_argument("--top", type=int, default=25)
    a = p.parse_args()
    try:
        with open(a.trace) as f:
            doc = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit(f"{a.trace}: not a readable Chrome trace ({e}); write one with amvs bench --trace")
    events = doc["traceEvents"] if isinstance(doc, dict) else doc
    spans = [e for e in events if e.get("ph") == "X" and "dur" in e]
    if not spans:
        sys.exit(f"{a.trace}: no complete ('X') events")
    by_thread = collections.defaultdict(list)
    for e in spans:
        by_thread[e.get("tid", 0)].append(e)
    total = collections.Counter()
    self_time = collections.Counter()
    calls = collections.Counter()
    wall = 0.0
    for tid, evs in by_thread.items():
        evs.sort(key=lambda e: (e["ts"], -e["dur"]))
        stack = []  # [event, time taken by children]
        for e in evs:
            while stack and stack[-1][0]["ts"] + stack[-1][0]["dur"] <= e["ts"]:
                done, children = stack.pop()
                self_time[done["name"]] += done["dur"] - children
            if stack:
                stack[-1][1] += e["dur"]
            else:
                wall += e["dur"]
            total[e["name"]] += e["dur"]
            calls[e["name"]] += 1
            stack.append([e, 0.0])
        while stack:
            done, children = stack.pop()
            self_time[done["name"]] += done["dur"] - children
    print(f"{'operator':48s} {'self ms':>9s} {'total ms':>9s} {'calls':>6s}")
    for name, t in self_time.most_common(a.top):
        print(f"{name[:48]:48s} {t / 1e3:9.1f} {total[name] / 1e3:9.1f} {calls[name]:6d}")
    print(f"{'(all top-level operators)':48s} {wall / 1e3:9.1f}")


if __name__ == "__main__":
    main()
