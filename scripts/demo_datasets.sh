#!/usr/bin/env bash
# A tour of the dataset tools (the main job is scripts/demo.sh): build, render synthetic multi-view data of every
# domain (MVSNet layout) and one RGB-D sequence (7-Scenes layout), load both back with the
# dataset readers, predict depth and confidence for one scan with the default weights, score
# them against the exact depth, fuse them into a point cloud, and print what was written.
#   scripts/demo_datasets.sh [OUTPUT_DIR]      (default: output/demo_datasets)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
out=${1:-$root/output/demo_datasets}

bash scripts/build.sh
amvs="$root/build/amvs"

echo "== rendering synthetic MVSNet scans (4 domains) into $out/mvsnet =="
"$amvs" render --domain all --scenes 1 --seed 7 --views 16 --out "$out/mvsnet"   # seed 7: no default-weights training scene
echo
echo "== rendering a synthetic RGB-D sequence into $out/rgbd =="
"$amvs" render --domain indoor-room --format rgbd --views 120 --width 320 --height 256 \
  --out "$out/rgbd"
echo
echo "== loading them back with the dataset readers =="
"$amvs" info "$out/mvsnet/indoor-room_7" --num-sources 4
echo
"$amvs" info "$out/rgbd/indoor-room_0" --num-sources 2 --depth-sampling inverse_depth
echo
scan=indoor-room_7
echo "== depth and confidence of $scan with the default weights (models/adaptive_mvs_default.pt) =="
"$amvs" infer "$out/mvsnet/$scan" -o "$out/infer" --num-views 3 --max-width 256 --max-height 192 \
  --num-depths 64 --depth-sampling inverse_depth --depth-min 0.3 --depth-max 20
echo
echo "== depth error of those maps against the renderer's exact depth =="
"$amvs" evaluate --depth-dir "$out/infer/$scan/depth_est" --gt-depth-dir "$out/mvsnet/$scan/depths" \
  --abs-thresholds 0.05 0.1 --json "$out/infer/$scan/depth_metrics.json"
echo
echo "== the classical floor: plane-sweep ZNCC stereo over the same hypotheses, scored the same way =="
"$amvs" infer "$out/mvsnet/$scan" -o "$out/infer_zncc" --num-views 3 --max-width 256 --max-height 192 \
  --num-depths 64 --depth-sampling inverse_depth --depth-min 0.3 --depth-max 20 --method zncc
"$amvs" evaluate --depth-dir "$out/infer_zncc/$scan/depth_est" --gt-depth-dir "$out/mvsnet/$scan/depths" \
  --abs-thresholds 0.05 0.1 --json "$out/infer_zncc/$scan/depth_metrics.json"
echo
echo "== fusing them into a point cloud =="
"$amvs" fuse "$out/infer/$scan" --pair "$out/mvsnet/$scan/pair.txt" --min-views 2 --conf 0.3 \
  -o "$out/infer/$scan.ply"
echo
echo "demo: done. Datasets under $out:"
for d in "$out"/mvsnet/* "$out"/rgbd/*; do
  printf '  %-60s %5d files\n' "$d" "$(find "$d" -type f | wc -l)"
done
