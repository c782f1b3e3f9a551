#!/usr/bin/env python3
"""Markdown tables of scripts/results_7scenes.sh: depth on the held-out frames per row
(OUT/eval/<row>/metrics.json from `amvs evaluate`), the adaptation runs (OUT/<run>/summary.json
from `amvs adapt-bag`) and the maps against the Kinect cloud (OUT/<run>/map_metrics.json).
  /usr/bin/python3 scripts/results_table.py OUT [--segments 700-749,750-849,850-999]

--segments adds the mean per-view AbsRel of frame ranges (on redkitchen, 750-849 is where the
camera nearly stops: at most 9-16 cm of baseline within 40 frames at 1.7 m depth).
"""
import argparse
import json
import os

ROWS = [
    ('zncc', 'ZNCC plane sweep (no learning)'),
    ('default', 'default weights (meta), no adaptation'),
    ('adapt_bag_default', 'default weights after `amvs adapt-bag` (offline)'),
    ('live_default', 'default weights after a live run (the node at real time)'),
    ('sup_only', 'supervised-only base weights, no adaptation'),
    ('adapt_bag_sup_only', 'supervised-only base weights after `amvs adapt-bag`'),
]
MAPS = [
    ('adapt_bag_default_noadapt', 'default weights, adaptation off (adapt-bag --no-adapt)'),
    ('adapt_bag_default', 'default weights, adaptation on (adapt-bag)'),
    ('live_default', 'default weights, live run (the node at real time), adaptation on'),
    ('adapt_bag_sup_only', 'supervised-only base weights, adaptation on (adapt-bag)'),
]


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def within(depth, t):
    for w in depth.get('within', []):
        if abs(w['threshold'] - t) < 1e-9:
            return '%.1f' % (100 * w['fraction'])
    return '-'


def segment_means(depth, segments):
    cells = []
    for lo, hi in segments:
        v = [i['abs_rel'] for i in depth['images'] if lo <= int(i['name']) <= hi]
        cells.append('%.3f' % (sum(v) / len(v)) if v else '-')
    return cells


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('out')
    ap.add_argument('--segments', default='700-749,750-849,850-999')
    args = ap.parse_args()
    out = args.out
    segments = [tuple(int(x) for x in part.split('-')) for part in args.segments.split(',')
                if part]
    print('### Depth on the held-out frames (Kinect depth as ground truth)\n')
    print('| row | AbsRel | MAE (m) | RMSE (m) | delta < 1.25 % | < 5 cm % | < 10 cm % | '
          '< 20 cm % | coverage % | views | ' +
          ' | '.join('AbsRel %d-%d' % seg for seg in segments) + ' |')
    print('|---|---|---|---|---|---|---|---|---|---|' + '---|' * len(segments))
    for key, name in ROWS:
        j = load(os.path.join(out, 'eval', key, 'metrics.json'))
        if not j:
            continue
        d = j['depth']
        print('| %s | %.4f | %.3f | %.3f | %.1f | %s | %s | %s | %.1f | %d | %s |' % (
            name, d['abs_rel'], d['mae'], d['rmse'], 100 * d['delta_1.25'], within(d, 0.05),
            within(d, 0.1), within(d, 0.2), 100 * d['coverage'], len(d['images']),
            ' | '.join(segment_means(d, segments))))
    print('\n### Adaptation runs over the adaptation frames\n')
    print('| run | wall s | keyframes selected / inferred / dropped | keyframes/s | steps | '
          'step ms | accepted / rejected / rollbacks | AbsRel of its own outputs |')
    print('|---|---|---|---|---|---|---|---|')
    for key in ('adapt_bag_default_noadapt', 'adapt_bag_default', 'adapt_bag_sup_only'):
        s = load(os.path.join(out, key, 'summary.json'))
        if not s:
            continue
        k, a, m = s['keyframes'], s['adaptation'], s.get('depth_metrics') or {}
        print('| %s | %.0f | %d / %d / %d | %.2f | %d | %.0f | %d / %d / %d | %s |' % (
            key, s['wall_seconds'], k['selected'], k['inferred'], k['dropped'],
            k['per_second'], a['steps'], a['mean_step_ms'], a['accepted_updates'],
            a['rejected_updates'], a['rollbacks'],
            '%.4f' % m['abs_rel'] if 'abs_rel' in m else '-'))
    print('\n### Maps of the adaptation frames against the Kinect cloud\n')
    print('| map | points | accuracy (cm) | completeness (cm) | overall (cm) | '
          'F-score 2 cm % | F-score 5 cm % | precision 2 cm % | recall 2 cm % |')
    print('|---|---|---|---|---|---|---|---|---|')
    for key, name in MAPS:
        j = load(os.path.join(out, key, 'map_metrics.json'))
        if not j:
            continue
        c = j['cloud']
        f = {round(t['threshold'], 3): t for t in c['thresholds']}
        print('| %s | %d | %.2f | %.2f | %.2f | %.1f | %.1f | %.1f | %.1f |' % (
            name, c['est_points'], 100 * c['accuracy'], 100 * c['completeness'],
            100 * c['overall'], 100 * f[0.02]['fscore'], 100 * f[0.05]['fscore'],
            100 * f[0.02]['precision'], 100 * f[0.02]['recall']))


if __name__ == '__main__':
    main()
