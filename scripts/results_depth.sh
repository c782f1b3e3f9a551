#!/usr/bin/env bash
# Depth quality of one checkpoint through the node's own pipeline (docs/RESULTS.md, "Depth
# through the pipeline"): each real sequence becomes a bag (amvs make-bag, with its depth),
# every keyframe goes through `amvs adapt-bag --no-adapt` with config/default.yaml (scene-fitted
# range, parallax test, the checkpoint's refinement), and the published depth is scored against
# the sensor's:
#   7scenes_test  7-Scenes frames 700..999: AbsRel, delta < 1.25, coverage of the pixels with
#                 ground truth (a withheld window counts as uncovered)
#   7scenes_map   7-Scenes frames 0..699: the same, and the fused map against a cloud
#                 back-projected from the Kinect depth (F-score at 2 and 5 cm)
#   tum           the TUM fr3/teddy excerpt (30 Hz bag of the 188 usable frames)
#   demo          the demo's warehouse-aisle bag (rendered, exact depth) at the node's 320x256
# Writes OUT/table.md (printed at the end) and OUT/<run>/ (summary.json, keyframes.csv, map.ply).
#   scripts/results_depth.sh [WEIGHTS] [OUT]   (defaults: models/adaptive_mvs_default.pt,
#                                              output/results_depth)
# env: SEVEN (../shared/data/7scenes-redkitchen), TUM (../shared/data/tum-fr3-teddy),
#      BAGS (folder for the bags, shared between runs: OUT/../bags), RUNS ("7scenes_test
#      7scenes_map tum demo"), ADAPT_ARGS (more adapt-bag options, e.g. --set k=v), AMVS
# A run whose summary.json exists is not rerun.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
weights=$(realpath "${1:-$root/models/adaptive_mvs_default.pt}")
out=$(realpath -m "${2:-$root/output/results_depth}")
AMVS=${AMVS:-$root/build/amvs}
seven=$(realpath -m "${SEVEN:-$root/../shared/data/7scenes-redkitchen}")
tum=$(realpath -m "${TUM:-$root/../shared/data/tum-fr3-teddy}")
bags=$(realpath -m "${BAGS:-$out/../bags}")
runs=" ${RUNS:-7scenes_test 7scenes_map tum demo} "
export PATH=/usr/bin:$PATH
mkdir -p "$out" "$bags"
want() { [[ "$runs" == *" $1 "* ]]; }
log() { echo "== $(date +%H:%M:%S) $* =="; }
k7=(--color-intrinsics 525 525 320 240)

make_bag() {  # BAG make-bag-arguments...
  local bag=$1; shift
  [ -f "$bag" ] && return 0
  log "bag $(basename "$bag")"
  "$AMVS" make-bag "$@" -o "$bag.tmp.bag" --with-depth --compression lz4 --force
  mv "$bag.tmp.bag" "$bag"
}
adapt_bag() {  # RUN BAG [adapt-bag options...]
  local run=$1 bag=$2; shift 2
  [ -f "$out/$run/summary.json" ] && return 0
  log "amvs adapt-bag --no-adapt: $run"
  # shellcheck disable=SC2086
  "$AMVS" adapt-bag "$bag" -o "$out/$run" -c "$weights" --no-adapt --force --no-images \
    ${ADAPT_ARGS:-} "$@" | tail -4
}

if want 7scenes_test; then
  make_bag "$bags/7scenes_700_999.bag" "$seven" "${k7[@]}" --first-frame 700
  adapt_bag 7scenes_test "$bags/7scenes_700_999.bag"
fi
if want 7scenes_map; then
  make_bag "$bags/7scenes_0_699.bag" "$seven" "${k7[@]}" --last-frame 699
  adapt_bag 7scenes_map "$bags/7scenes_0_699.bag"
  gt=$bags/kinect_gt_0_699.ply
  [ -f "$gt" ] || /usr/bin/python3 "$root/scripts/rgbd_gt_cloud.py" "$seven" "$gt" --last 699 \
    --stride 5 --pixel-stride 2 --voxel 0.01
  if [ ! -f "$out/7scenes_map/map_metrics.json" ]; then
    "$AMVS" evaluate --cloud "$out/7scenes_map/map.ply" --gt-cloud "$gt" --thresholds 0.02 0.05 \
      --cap 0.2 --json "$out/7scenes_map/map_metrics.json.tmp" >/dev/null
    mv "$out/7scenes_map/map_metrics.json.tmp" "$out/7scenes_map/map_metrics.json"
  fi
fi
if want tum; then
  make_bag "$bags/tum_teddy.bag" "$tum" --format tum --rate 30
  adapt_bag tum "$bags/tum_teddy.bag"
fi
if want demo; then
  demo_bag=$bags/demo_warehouse.bag
  if [ ! -f "$demo_bag" ]; then  # the sequence of scripts/demo.sh
    "$AMVS" render --domain warehouse-aisle --format rgbd --views 90 --stride 3 --width 320 \
      --height 256 --seed 7 --out "$bags/demo_sequence" >/dev/null
    make_bag "$demo_bag" "$bags/demo_sequence/warehouse-aisle_7" --rate 3
  fi
  adapt_bag demo "$demo_bag"
fi

/usr/bin/python3 - "$out" "$weights" <<'EOF'
import json, os, sys
out, weights = sys.argv[1], sys.argv[2]
rows = []
for run, what in [("7scenes_test", "7-Scenes 700..999"), ("7scenes_map", "7-Scenes 0..699"),
                  ("tum", "TUM fr3/teddy excerpt"), ("demo", "demo (warehouse-aisle)")]:
    p = os.path.join(out, run, "summary.json")
    if not os.path.exists(p):
        continue
    s = json.load(open(p))
    m = s.get("depth_metrics") or {}
    k = s.get("keyframes", {})
    f5 = f2 = ""
    mp = os.path.join(out, run, "map_metrics.json")
    if os.path.exists(mp):
        mm = json.load(open(mp))
        for t in mm.get("thresholds") or mm.get("cloud", {}).get("thresholds", []):
            if abs(t["threshold"] - 0.05) < 1e-9: f5 = "%.1f" % (100 * t["fscore"])
            if abs(t["threshold"] - 0.02) < 1e-9: f2 = "%.1f" % (100 * t["fscore"])
    rows.append("| %s | %s | %s | %s | %s | %s | %s | %s |" % (
        what, k.get("inferred", ""), k.get("withheld", ""),
        "%.3f" % m["abs_rel"] if m.get("abs_rel") is not None else "n/a",
        "%.1f" % (100 * m["delta_125"]) if m.get("delta_125") is not None else "n/a",
        "%.1f" % (100 * m["coverage"]) if "coverage" in m else "", f2, f5))
table = ["weights: " + weights, "",
         "| sequence | keyframes inferred | withheld | AbsRel | delta < 1.25 % | coverage % | map F 2 cm % | map F 5 cm % |",
         "|---|---|---|---|---|---|---|---|"] + rows
open(os.path.join(out, "table.md"), "w").write("\n".join(table) + "\n")
print("\n".join(table))
EOF
