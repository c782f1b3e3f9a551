#!/usr/bin/env python3
"""Summary of scripts/demo.sh: the live node runs with adaptation on and off (metrics.json of
demo_recorder.py) and the offline passes of the default and the adapted weights over the same
bag (summary.json of `amvs adapt-bag --no-adapt`). Writes OUT/summary.md and OUT/summary.json
and prints the Markdown.
  /usr/bin/python3 scripts/demo_summary.py OUT [--wall-seconds S]
"""
import argparse
import json
import os
import sys


def load(path):
    if not os.path.isfile(path):
        return None
    with open(path) as f:
        return json.load(f)


def pct(x):
    return '%.1f %%' % (100.0 * x)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('out')
    ap.add_argument('--wall-seconds', type=float, default=None,
                    help='wall-clock time of the whole demo, for the summary')
    ap.add_argument('--domain', default='warehouse-aisle')
    args = ap.parse_args()
    out = os.path.abspath(args.out)
    on = load(os.path.join(out, 'adapt_on', 'metrics.json'))
    off = load(os.path.join(out, 'adapt_off', 'metrics.json'))
    base = load(os.path.join(out, 'offline_default', 'summary.json'))
    adapted = load(os.path.join(out, 'offline_adapted', 'summary.json'))
    if on is None or off is None:
        sys.exit('demo_summary: %s/adapt_on/metrics.json or adapt_off/metrics.json is missing: '
                 'a node run did not finish (see the roslaunch output above)' % out)

    lines = ['# adaptive_mvs demo', '']
    lines.append('A rendered sequence of the **%s** domain (held out of the default weights\' '
                 'training), %d images over %.0f s of bag time, replayed into the mapping node '
                 '(`launch/demo.launch`) with the default weights, once with online '
                 'self-supervised adaptation and once without.' % (
                     args.domain, on['bag_images'], on['bag_seconds']))
    lines.append('')
    lines.append('## Depth error against the exact ground truth')
    lines.append('')
    lines.append('| run | depth maps | AbsRel | MAE (m) | RMSE (m) | delta < 1.25 | < 5 cm | '
                 'AbsRel 1st half | AbsRel 2nd half | keyframes/s |')
    lines.append('|---|---|---|---|---|---|---|---|---|---|')
    for name, r in (('live, adaptation on', on), ('live, adaptation off', off)):
        m = r['mean']
        lines.append('| %s | %d | %.4f | %.3f | %.3f | %s | %s | %s | %.4f | %.2f |' % (
            name, r['depth_maps'], m['abs_rel'], m['mae'], m['rmse'], pct(m['delta_1_25']),
            pct(m['within_5cm']),
            '%.4f' % r['first_half_abs_rel'] if r['first_half_abs_rel'] is not None else '-',
            r['second_half_abs_rel'], r['keyframes_per_s']))
    lines.append('')
    lines.append('Live runs: the mean over the published depth maps (each map its own mean). '
                 'With adaptation on, the early maps come from the default weights and the '
                 'later ones from adapted weights once the guard accepts them.')
    a = on.get('node', {})
    if a:
        lines.append('Adaptation on: %d steps (%.0f ms each), %d updates accepted, %d rejected, '
                     '%d rollbacks, weights version %d at the end; %d keyframes, %d inferred, '
                     '%d dropped while busy.' % (
                         a['steps'], a['mean_adaptation_ms'], a['accepted_updates'],
                         a['rejected_updates'], a['rollbacks'], a['weights_version'],
                         a['keyframes'], a['inferences'], a['keyframes_dropped']))
    b = off.get('node', {})
    if b:
        lines.append('Adaptation off: %d keyframes, %d inferred, %d dropped; inference %.0f ms '
                     'on average (on: %.0f ms).' % (
                         b['keyframes'], b['inferences'], b['keyframes_dropped'],
                         b['mean_inference_ms'], a.get('mean_inference_ms', float('nan'))))
    lines.append('')
    if base and adapted and base.get('depth_metrics') and adapted.get('depth_metrics'):
        lines.append('Offline, every keyframe of the same bag (`amvs adapt-bag --no-adapt`, '
                     'nothing dropped; pixels pooled over all maps):')
        lines.append('')
        lines.append('| weights | keyframes | AbsRel | MAE (m) | RMSE (m) | delta < 1.25 |')
        lines.append('|---|---|---|---|---|---|')
        for name, r in (('default', base), ('adapted in the live run (weights.pt)', adapted)):
            m = r['depth_metrics']
            lines.append('| %s | %d | %.4f | %.3f | %.3f | %s |' % (
                name, m['keyframes'], m['abs_rel'], m['mae'], m['rmse'], pct(m['delta_125'])))
        gain = (base['depth_metrics']['abs_rel'] - adapted['depth_metrics']['abs_rel']) / max(
            base['depth_metrics']['abs_rel'], 1e-12)
        lines.append('')
        lines.append('Adaptation gain of the saved weights: AbsRel %s by %.1f %%.' % (
            'lower' if gain > 0 else 'higher', abs(100.0 * gain)))
        lines.append('')
    lines.append('## Files')
    lines.append('')
    for name, r in (('adaptation on', on), ('adaptation off', off)):
        f = r['files']
        picture = os.path.splitext(f['map'])[0] + '.png' if f['map'] else None
        lines.append('- %s: map `%s` (picture `%s`), weights `%s`, strip `%s`, adaptation log '
                     '`%s` and plot `%s`, per-keyframe errors `%s`' % (
                         name, f['map'], picture if picture and os.path.isfile(picture) else '-',
                         f['weights'], f['strip'], f['adaptation_csv'], f['adaptation_plot'],
                         f['keyframes_csv']))
    if base:
        lines.append('- offline passes: `%s`, `%s`' % (
            os.path.join(out, 'offline_default'), os.path.join(out, 'offline_adapted')))
    lines.append('- this summary: `%s`' % os.path.join(out, 'summary.md'))
    if args.wall_seconds is not None:
        lines.append('')
        lines.append('Demo wall-clock time: %.0f s.' % args.wall_seconds)
    text = '\n'.join(lines) + '\n'
    for name, content in (('summary.md', text), ('summary.json', json.dumps(
            {'adapt_on': on, 'adapt_off': off, 'offline_default': base,
             'offline_adapted': adapted, 'wall_seconds': args.wall_seconds}, indent=2))):
        tmp = os.path.join(out, '.' + name + '.tmp')
        with open(tmp, 'w') as f:
            f.write(content)
        os.replace(tmp, os.path.join(out, name))
    print(text)


if __name__ == '__main__':
    main()
