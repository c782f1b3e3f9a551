#!/usr/bin/env python3
"""Adaptation against no adaptation, per sequence and adapter setting, from `amvs adapt-bag` runs.

    /usr/bin/python3 scripts/adaptation_table.py ROOT --configs off base st ... \
        --seqs 7s tum demo [--labels "no adaptation" default ...] [--oracle oracle] [-o plot.png]

ROOT/<config>/<seq>/summary.json are adapt-bag outputs over the same bag; the first config is
the run without adaptation (`--no-adapt`). For every other run it prints, as a markdown table,
the prequential second half (each keyframe scored with the weights that inferred it) and the
saved weights scored over the whole bag (summary.json `final_weights`, adapt-bag's second
pass), each as AbsRel with its change against no adaptation; with --oracle, the share of the
oracle's gain on the saved weights that each setting recovers. With -o it draws both changes
as grouped bars (Debian's python3-matplotlib). A missing run is left blank.
"""
import argparse
import json
import os
import sys


def load(root, config, seq):
    path = os.path.join(root, config, seq, 'summary.json')
    if not os.path.isfile(path):
        return None
    with open(path) as f:
        return json.load(f)


def second_half(summary):
    p = summary.get('prequential') if summary else None
    return p['second_half']['abs_rel'] if p else None


def overall(summary):
    m = summary.get('depth_metrics') if summary else None
    return m['abs_rel'] if m else None


def final(summary):
    f = summary.get('final_weights') if summary else None
    return f['depth_metrics']['abs_rel'] if f and f.get('depth_metrics') else None


def change(value, base):
    if value is None or base is None or base <= 0:
        return None
    return 100.0 * (value / base - 1.0)


def cell(value, delta):
    if value is None:
        return ''
    return '%.4f (%+.1f %%)' % (value, delta) if delta is not None else '%.4f' % value


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('root')
    parser.add_argument('--configs', nargs='+', required=True,
                        help='run folders under ROOT; the first is the run without adaptation')
    parser.add_argument('--seqs', nargs='+', required=True, help='sequence folders in each run')
    parser.add_argument('--labels', nargs='*', help='one label per config (default: its name)')
    parser.add_argument('--oracle', help='the config that is the supervised oracle')
    parser.add_argument('-o', '--output', help='PNG of the changes')
    args = parser.parse_args()
    labels = args.labels or args.configs
    if len(labels) != len(args.configs):
        sys.exit('adaptation_table.py: give one label per config')
    off = args.configs[0]
    base = {s: load(args.root, off, s) for s in args.seqs}
    if all(b is None for b in base.values()):
        sys.exit('adaptation_table.py: no run without adaptation under %s/%s' % (args.root, off))
    changes = {}  # (config, seq) -> (second-half change, final change)
    header = '| setting | ' + ' | '.join('%s 2nd half | %s saved weights' % (s, s)
                                          for s in args.seqs) + ' |'
    print(header)
    print('|---' * (1 + 2 * len(args.seqs)) + '|')
    row = ['no adaptation']
    for s in args.seqs:
        row += [cell(second_half(base[s]), None), cell(overall(base[s]), None)]
    print('| ' + ' | '.join([labels[0]] + row[1:]) + ' |')
    for config, label in zip(args.configs[1:], labels[1:]):
        row = [label]
        for s in args.seqs:
            run = load(args.root, config, s)
            pre = second_half(run)
            fin = final(run)
            dp = change(pre, second_half(base[s]))
            df = change(fin, overall(base[s]))
            changes[(config, s)] = (dp, df)
            row += [cell(pre, dp), cell(fin, df)]
        print('| ' + ' | '.join(row) + ' |')
    if args.oracle:
        print('\nShare of the oracle\'s gain on the saved weights (%s):' % args.oracle)
        for config, label in zip(args.configs[1:], labels[1:]):
            if config == args.oracle:
                continue
            shares = []
            for s in args.seqs:
                mine = changes.get((config, s), (None, None))[1]
                best = changes.get((args.oracle, s), (None, None))[1]
                shares.append('%s %s' % (s, '%.0f %%' % (100 * mine / best)
                                         if mine is not None and best and best < 0 else 'n/a'))
            print('  %s: %s' % (label, ', '.join(shares)))
    if args.output:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
        width = 0.8 / max(1, len(args.configs) - 1)
        for panel, (ax, title) in enumerate(zip(axes, ('prequential second half',
                                                       'saved weights, whole bag'))):
            for k, (config, label) in enumerate(zip(args.configs[1:], labels[1:])):
                xs, ys = [], []
                for i, s in enumerate(args.seqs):
                    v = changes.get((config, s), (None, None))[panel]
                    if v is not None:
                        xs.append(i + (k - (len(args.configs) - 2) / 2) * width)
                        ys.append(v)
                ax.bar(xs, ys, width, label=label)
            ax.axhline(0, color='black', linewidth=0.8)
            ax.axhline(1, color='red', linewidth=0.8, linestyle='--')
            ax.set_xticks(range(len(args.seqs)))
            ax.set_xticklabels(args.seqs)
            ax.set_title(title)
            ax.grid(axis='y', alpha=0.3)
        axes[0].set_ylabel('AbsRel change against no adaptation (%)')
        # Below the panels, so that no bar is hidden behind it.
        handles, names = axes[1].get_legend_handles_labels()
        columns = min(4, max(1, len(names)))
        rows = (len(names) + columns - 1) // columns
        fig.legend(handles, names, loc='lower center', ncol=columns, fontsize=8)
        fig.suptitle('Online adaptation: lower is better; dashed: the 1 % bound')
        fig.tight_layout(rect=(0, 0.05 * rows, 1, 1))
        fig.savefig(args.output, dpi=110)
        print('\nwrote', args.output)


if __name__ == '__main__':
    main()
