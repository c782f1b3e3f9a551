#!/usr/bin/env bash
# Soak: KEYFRAMES keyframes through the mapping pipeline with online adaptation on
# (`amvs adapt-bag` over a long rendered sequence: every frame a keyframe), the process's
# resident memory sampled every second. Checks at the end:
#   - memory growth after warm-up (the first 10 % of the run) below 50 MB;
#   - the map within map_max_voxels (set low here, so that eviction runs all the time);
#   - no non-finite value in any published confidence, nor in depth where confidence > 0.
# Writes OUT/rss.csv (seconds, rss_mb), OUT/rss.png, OUT/soak.json and the adapt-bag run in
# OUT/run/. Exit code 1 when a check fails.
#   scripts/soak.sh [--keyframes 3000] [--max-voxels 20000] [--steps-per-keyframe 1] [OUT]
#   (default output/soak). One adaptation step per keyframe keeps 3,000 keyframes within an
#   hour on one core; every step still runs the whole adaptation path (replay, guard, swap).
#   The adaptation thread runs at nice 0 here: offline, every keyframe waits for its steps, and
#   at the node's nice 19 anything else busy on the machine (a build) would starve the run.
# env: AMVS (build/amvs), THREADS (1)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
AMVS=${AMVS:-$root/build/amvs}
keyframes=3000 max_voxels=20000 steps=1 out=""
while [ $# -gt 0 ]; do
  case $1 in
    --keyframes) keyframes=$2; shift 2 ;;
    --max-voxels) max_voxels=$2; shift 2 ;;
    --steps-per-keyframe) steps=$2; shift 2 ;;
    -h|--help) sed -n 2,14p "$0"; exit 0 ;;
    -*) echo "soak.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) out=$1; shift ;;
  esac
done
out=$(realpath -m "${out:-$root/output/soak}")
export PATH=/usr/bin:$PATH
mkdir -p "$out"
seq_dir="$out/sequence"
bag="$out/sequence_$keyframes.bag"
if [ ! -f "$bag" ]; then
  echo "== $(date +%T) rendering $keyframes frames and the bag =="
  rm -rf "$seq_dir"
  # The robot path at every 3rd frame of 30 Hz: 5 cm or more between frames in most places.
  "$AMVS" render --domain warehouse-aisle --format rgbd --views "$keyframes" --stride 3 \
    --width 160 --height 128 --threads "${THREADS:-1}" --out "$seq_dir" >"$out/render.log" 2>&1
  "$AMVS" make-bag "$seq_dir"/warehouse-aisle_0 -o "$bag.tmp.bag" --with-depth --force \
    >>"$out/render.log" 2>&1
  mv "$bag.tmp.bag" "$bag"
fi

echo "== $(date +%T) adapt-bag over $keyframes frames, every frame a keyframe =="
rm -rf "$out/run"
"$AMVS" adapt-bag "$bag" -o "$out/run" --threads "${THREADS:-1}" --device cpu --no-images \
  --set max_input_width=160 --set max_input_height=128 \
  --set keyframe_min_translation=0 --set keyframe_min_rotation_deg=0 \
  --set adaptation_steps_per_keyframe="$steps" --set adaptation_nice=0 \
  --set map_max_voxels="$max_voxels" >"$out/adapt_bag.log" 2>&1 &
pid=$!
t0=$(date +%s.%N)
echo "seconds,rss_mb" >"$out/rss.csv"
while kill -0 $pid 2>/dev/null; do
  rss_kb=$(awk '/^VmRSS/ {print $2}' /proc/$pid/status 2>/dev/null || true)
  [ -n "$rss_kb" ] && awk -v t="$(date +%s.%N)" -v t0="$t0" -v kb="$rss_kb" \
    'BEGIN {printf "%.1f,%.1f\n", t - t0, kb / 1024}' >>"$out/rss.csv"
  sleep 1
done
rc=0
wait $pid || rc=$?
[ $rc -eq 0 ] || { tail -20 "$out/adapt_bag.log"; echo "soak.sh: adapt-bag failed (rc $rc)" >&2; exit 1; }

/usr/bin/python3 - "$out" "$max_voxels" <<'EOF'
import csv, glob, json, math, os, struct, sys
import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt

out, max_voxels = sys.argv[1], int(sys.argv[2])
rows = [(float(r['seconds']), float(r['rss_mb'])) for r in csv.DictReader(open(out + '/rss.csv'))]
summary = json.load(open(out + '/run/summary.json'))

def read_pfm(path):
    with open(path, 'rb') as f:
        kind = f.readline().strip()
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        fmt = '<' if scale < 0 else '>'
        n = w * h * (3 if kind == b'PF' else 1)
        return struct.unpack(fmt + '%df' % n, f.read(4 * n))

bad_conf = bad_depth = maps = 0
for path in sorted(glob.glob(out + '/run/confidence/*.pfm')):
    conf = read_pfm(path)
    depth = read_pfm(path.replace('/confidence/', '/depth/'))
    maps += 1
    bad_conf += sum(1 for c in conf if not math.isfinite(c))
    bad_depth += sum(1 for c, d in zip(conf, depth) if c > 0 and not math.isfinite(d))

t_end = rows[-1][0] if rows else 0

def median_between(a, b):  # median resident memory between fractions a and b of the run
    v = sorted(r[1] for r in rows if a * t_end <= r[0] <= b * t_end)
    return v[len(v) // 2] if v else float('nan')

# Growth: the last tenth of the run against the tenth after warm-up, as medians (an
# adaptation step allocates and frees tens of MB; a leak moves the median).
after_warmup, at_end = median_between(0.1, 0.2), median_between(0.9, 1.0)
growth = at_end - after_warmup
voxels = summary['map']['voxels']
result = {
    'keyframes_inferred': summary['keyframes']['inferred'],
    'keyframes_withheld': summary['keyframes']['withheld'],
    'adaptation_steps': summary['adaptation']['steps'],
    'accepted_updates': summary['adaptation']['accepted_updates'],
    'rollbacks': summary['adaptation']['rollbacks'],
    'seconds': t_end,
    'rss_mb_after_warmup': after_warmup,
    'rss_mb_at_end': at_end,
    'rss_mb_peak': max(r[1] for r in rows) if rows else None,
    'rss_growth_after_warmup_mb': growth,
    'map_voxels': voxels,
    'map_max_voxels': max_voxels,
    'depth_maps_checked': maps,
    'non_finite_confidence_values': bad_conf,
    'non_finite_confident_depth_values': bad_depth,
}
checks = {
    'memory growth after warm-up < 50 MB': growth < 50,
    'map within map_max_voxels': voxels <= max_voxels,
    'no non-finite published value': bad_conf == 0 and bad_depth == 0,
    'every keyframe delivered a depth map': maps == result['keyframes_inferred'] + result['keyframes_withheld'],
}
result['checks'] = checks
json.dump(result, open(out + '/soak.json', 'w'), indent=2)
fig, ax = plt.subplots(figsize=(7, 3.2))
ax.plot([r[0] for r in rows], [r[1] for r in rows])
ax.axvline(0.1 * t_end, color='grey', ls='--', lw=0.8, label='end of warm-up')
ax.set_xlabel('seconds'); ax.set_ylabel('resident memory (MB)')
ax.set_title('amvs adapt-bag, %d keyframes, adaptation on' % result['keyframes_inferred'])
ax.legend(); fig.tight_layout(); fig.savefig(out + '/rss.png', dpi=100)
print(json.dumps(result, indent=2))
sys.exit(0 if all(checks.values()) else 1)
EOF
