#!/usr/bin/env python3
"""Each validation source's AbsRel at one step of several `amvs train` runs, against a label per
run (e.g. the number of real sequences trained on): the "curve against the amount of data".

    /usr/bin/python3 scripts/plot_data_amount.py RUN_DIR [RUN_DIR ...] --step 1000 \
        --labels "xyz" "xyz + icl" "xyz + rpy + icl" [--start] [-o amount.png]

Reads RUN_DIR/val_sources.csv (amvs train --val-samples-per-source). --start adds the first
run's step-0 validation as the point before any of them (the weights they all started from).
Prints the table and, with -o, draws one line per source (Debian's python3-matplotlib).
"""
import argparse
import csv
import os
import sys


def read(run, step):
    path = os.path.join(run, 'val_sources.csv')
    if not os.path.isfile(path):
        sys.exit('plot_data_amount.py: no %s (train with --val-samples-per-source)' % path)
    values = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            try:
                if int(row['step']) == step:
                    values[row['source']] = float(row['abs_rel'])  # a repeated step: the last
            except (KeyError, ValueError):
                continue
    if not values:
        sys.exit('plot_data_amount.py: %s has no validation at step %d' % (path, step))
    return values


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('runs', nargs='+')
    parser.add_argument('--step', type=int, required=True)
    parser.add_argument('--labels', nargs='*')
    parser.add_argument('--start', action='store_true', help="add the first run's step 0")
    parser.add_argument('-o', '--output')
    args = parser.parse_args()
    labels = args.labels or [os.path.basename(os.path.normpath(r)) for r in args.runs]
    if len(labels) != len(args.runs):
        sys.exit('plot_data_amount.py: give one label per run')
    columns = [read(r, args.step) for r in args.runs]
    if args.start:
        columns.insert(0, read(args.runs[0], 0))
        labels = ['start'] + labels
    sources = [s for s in columns[-1] if all(s in c for c in columns)]
    print('| source | ' + ' | '.join(labels) + ' |')
    print('|---' * (len(labels) + 1) + '|')
    for s in sources:
        print('| %s | %s |' % (s, ' | '.join('%.3f' % c[s] for c in columns)))
    if args.output:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for s in sources:
            ax.plot(range(len(labels)), [c[s] for c in columns], marker='o', label=s)
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels)
        ax.set_ylabel('AbsRel at step %d' % args.step)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1, 1))
        fig.tight_layout()
        fig.savefig(args.output, dpi=110)
        print('wrote', args.output)


if __name__ == '__main__':
    main()
