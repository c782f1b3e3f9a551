#!/usr/bin/env bash
# Depth quality of checkpoints on real sequences under one fixed protocol, the way a user first
# tries weights on their own data: `amvs infer` on fixed reference views at 320 pixels wide,
# N = 4 sources chosen by parallax (5..10 degrees, up to 90 frames away), D = 64 planes uniform
# in inverse depth over a fixed 0.5..8 m range (no scene fitting), scored against the sensor's
# depth with `amvs evaluate`. Unlike scripts/results_depth.sh (the node's pipeline, which fits
# the range to the scene), this shows what the weights do on their own when the range is wide.
#
#   scripts/results_fixed_range.sh OUT LABEL=WEIGHTS [LABEL=WEIGHTS ...]
#
# Sequences (each skipped, with a line saying so, when its folder is missing):
#   7scenes     7-Scenes redkitchen frames 700..999     SEVEN  (../shared/data/7scenes-redkitchen)
#   teddy       TUM fr3/teddy excerpt                   TUM    (../shared/data/tum-fr3-teddy)
#   cabinet     TUM fr3/cabinet, 58 keyframes (TUM layout; stamps = ground-truth stamps),
#               each with its nearest keyframes
#                                                       CABINET (unset: skipped)
#   xyz_held    TUM fr1/xyz from frame 660 (v3's held-out part)       FR1_XYZ (unset: skipped)
#   rpy_held    TUM fr1/rpy from frame 570 (parallax 2 degrees or more)  FR1_RPY
#   icl_held    ICL-NUIM office trajectory 0 from frame 1260          ICL0
#   EXTRA       more sequences: "name|path|infer options;name|path|options"
# env: AMVS (build/amvs), THREADS (2), RANGE ("0.5 8"), SEQS (the names to run; default all)
# Writes OUT/LABEL/NAME/ (infer output, eval.json) and OUT/table.md: per sequence and weights
# AbsRel / delta < 1.25 / coverage, and the views whose median depth ratio (estimate over
# sensor) is beyond 1.2 (too far) or under 1/1.2 (too near), and OUT/fixed_range.png (the AbsRel
# as bars). A finished eval.json is not rerun.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
if [ $# -lt 2 ]; then
  sed -n '2,/^set -euo/p' "$0" | sed '$d' >&2
  exit 2
fi
out=$(realpath -m "$1"); shift
AMVS=${AMVS:-$root/build/amvs}
threads=${THREADS:-2}
read -r dmin dmax <<<"${RANGE:-0.5 8}"
shared=$root/../shared/data
sel="--min-parallax 5 --max-parallax 10 --max-frame-gap 90"
seqs=()
add() {  # NAME FOLDER OPTIONS...
  local name=$1 dir=$2; shift 2
  if [ -z "$dir" ] || [ ! -d "$dir" ]; then
    echo "results_fixed_range.sh: $name skipped (no folder: '${dir}')" >&2
    return 0
  fi
  seqs+=("$name|$(realpath "$dir")|$*")
}
add 7scenes "${SEVEN:-$shared/7scenes-redkitchen}" --format rgbd --color-intrinsics 525 525 320 240 \
  --first-frame 700 --ref-stride 15 $sel
add teddy "${TUM:-$shared/tum-fr3-teddy}" --format tum --ref-stride 10 $sel
# keyframes about 0.7 s apart: the nearest ones, whatever their parallax
add cabinet "${CABINET:-}" --format tum --tum-camera fr3 --ref-stride 2 --max-frame-gap 4
add xyz_held "${FR1_XYZ:-}" --format tum --tum-camera ros-default --first-frame 660 --ref-stride 6 $sel
# mostly rotation: any neighbour with 2 degrees of parallax or more
add rpy_held "${FR1_RPY:-}" --format tum --tum-camera ros-default --first-frame 570 --ref-stride 4 \
  --min-parallax 2 --max-frame-gap 90
add icl_held "${ICL0:-}" --format tum --tum-camera icl-nuim --first-frame 1260 --ref-stride 12 $sel
if [ -n "${EXTRA:-}" ]; then
  IFS=';' read -ra extra <<<"$EXTRA"
  for e in "${extra[@]}"; do
    IFS='|' read -r n d o <<<"$e"
    # shellcheck disable=SC2086
    add "$n" "$d" $o
  done
fi
want=" ${SEQS:-} "
mkdir -p "$out"
labels=()
for spec in "$@"; do
  label=${spec%%=*}
  weights=$(realpath "${spec#*=}")
  labels+=("$label")
  for s in "${seqs[@]}"; do
    IFS='|' read -r name dir opts <<<"$s"
    [ -n "${SEQS:-}" ] && [[ "$want" != *" $name "* ]] && continue
    run=$out/$label/$name
    [ -f "$run/eval.json" ] && continue
    echo "== $(date +%H:%M:%S) $label: $name =="
    rm -rf "$run"
    # shellcheck disable=SC2086
    "$AMVS" infer "$dir" $opts -n 4 -d 64 --depth-min "$dmin" --depth-max "$dmax" \
      --depth-sampling inverse_depth --max-width 320 --max-height 256 --threads "$threads" \
      -c "$weights" -o "$run" --no-images 2>&1 | grep -E "^infer:|ms per view" || true
    scene=$(find "$run" -mindepth 2 -maxdepth 2 -type d -name depth_est | head -1)
    "$AMVS" evaluate --depth-dir "$scene" --gt-depth-dir "$(dirname "$scene")/depth_gt" \
      --json "$run/eval.json.tmp" >/dev/null
    mv "$run/eval.json.tmp" "$run/eval.json"
  done
done
/usr/bin/python3 "$root/scripts/fixed_range_table.py" "$out" "${labels[@]}" --plot "$out/fixed_range.png" |
  tee "$out/table.md"
