#!/usr/bin/env bash
# The main job on its built-in default: build, render synthetic multi-view data of every
# domain (MVSNet layout) and one RGB-D sequence (7-Scenes layout), load both back with the
# dataset readers, and print what was written.
#   scripts/demo.sh [OUTPUT_DIR]      (default: output/demo)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
out=${1:-$root/output/demo}

bash scripts/build.sh
amvs="$root/build/amvs"

echo "== rendering synthetic MVSNet scans (4 domains) into $out/mvsnet =="
"$amvs" render --domain all --scenes 1 --views 16 --out "$out/mvsnet"
echo
echo "== rendering a synthetic RGB-D sequence into $out/rgbd =="
"$amvs" render --domain indoor-room --format rgbd --views 120 --width 320 --height 256 \
  --out "$out/rgbd"
echo
echo "== loading them back with the dataset readers =="
"$amvs" info "$out/mvsnet/indoor-room_0" --num-sources 4
echo
"$amvs" info "$out/rgbd/indoor-room_0" --num-sources 2 --depth-sampling inverse_depth
echo
echo "demo: done. Datasets under $out:"
for d in "$out"/mvsnet/* "$out"/rgbd/*; do
  printf '  %-60s %5d files\n' "$d" "$(find "$d" -type f | wc -l)"
done
