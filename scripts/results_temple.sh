#!/usr/bin/env bash
# The Middlebury templeSparseRing figures of docs/RESULTS.md (real object, no ground-truth
# depth): depth and confidence of all 16 views with the default weights and with the ZNCC
# baseline over the same hypotheses (the object's bounding box gives the depth range), fused
# into point clouds, their self-consistency (how many pixels 2+ neighbour views confirm), and
# pictures of the clouds from two of the cameras.
#   scripts/results_temple.sh [TEMPLE_DIR] [OUT]   (defaults: ../shared/data/middlebury-templeSR,
#                                                   output/results_temple)
# env: AMVS (build/amvs), DEPTHS (64), SIZE (640x480 input; e.g. 320x256 for a quick look)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
data=$(realpath "${1:-$root/../shared/data/middlebury-templeSR}")
out=$(realpath -m "${2:-$root/output/results_temple}")
AMVS=${AMVS:-$root/build/amvs}
size=${SIZE:-640x480}
bbox=(--bbox -0.073568 0.021728 -0.012445 0.028855 0.181892 0.062736)  # README.txt of the set
mkdir -p "$out"
for method in network zncc; do
  [ -d "$out/$method" ] && [ -f "$out/$method.ply" ] && continue
  echo "== $method: depth of the 16 views =="
  rm -rf "${out:?}/$method"
  "$AMVS" infer "$data" --format middlebury "${bbox[@]}" -o "$out/$method" --num-sources 4 \
    --num-depths "${DEPTHS:-64}" --max-width "${size%x*}" --max-height "${size#*x}" \
    --method "$method" | tee "$out/$method.infer.log"
  scene=$(basename "$(dirname "$(find "$out/$method" -name pair.txt | head -1)")")
  echo "== $method: fused (confidence > 0.5 for the network, >= 2 agreeing views) =="
  conf=0.5
  [ "$method" = zncc ] && conf=0.3
  "$AMVS" fuse "$out/$method/$scene" --min-views 2 --conf $conf -o "$out/$method.ply" \
    | tee "$out/$method.fuse.log"
  cams=("$out/$method/$scene"/cams/*_cam.txt)
  /usr/bin/python3 "$root/scripts/render_cloud.py" "$out/$method.ply" "$out/$method.png" \
    --cam "${cams[0]}" --cam "${cams[8]}" --point-size 2 \
    --title "templeSR, $method: fused cloud seen from views 1 and 9"
done
echo "results_temple.sh: clouds $out/{network,zncc}.ply, pictures $out/{network,zncc}.png"
