#!/usr/bin/env bash
# Point-cloud columns of the ablation: for every fine-tuned model of scripts/ablation.sh, infer
# depth on the target domain's evaluation scans, fuse it (MVSNet consistency test), and score the
# cloud against the ground-truth surface (all views' exact depths fused without filtering).
#   scripts/ablation_clouds.sh ABLATION_DIR     env: SEEDS ("1 2"), DATA (ABLATION_DIR/data),
#   WIDTH (160), DEPTHS (16), THREADS (1), AMVS
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:?usage: scripts/ablation_clouds.sh ABLATION_DIR}
AMVS=${AMVS:-$root/build/amvs}
data=${DATA:-$out/data}
SEEDS=${SEEDS:-"1 2"}
T=${THREADS:-1}
# The renders' cams hold 192 hypotheses over the scan's depth range; D of them spanning the same
# range (as in training) need the interval scaled by 191 / (D - 1).
D=${DEPTHS:-16}
scale=$(awk -v d="$D" 'BEGIN { printf "%.6f", 191 / (d - 1) }')
scans=$(ls -d "$data"/target_eval/*/)
mkdir -p "$out/clouds/gt"
for scan in $scans; do
  name=$(basename "$scan")
  [ -f "$out/clouds/gt/$name.ply" ] || "$AMVS" fuse "$scan" --depth-dir depths --conf-dir none \
      --min-views 0 --threads "$T" -o "$out/clouds/gt/$name.ply" > /dev/null
done
for seed in $SEEDS; do
  for row in self_only self_ft sup_ft meta_nomask_ft meta_ft; do
    model=$out/seed$seed/$row/model_last.pt
    [ -f "$model" ] || continue
    result=$out/seed$seed/$row/clouds
    [ -f "$result/done" ] && continue
    mkdir -p "$result"
    for scan in $scans; do
      name=$(basename "$scan")
      "$AMVS" infer "$scan" -c "$model" -o "$result/infer" --num-views 3 --max-width "${WIDTH:-160}" \
          --num-depths "$D" --interval-scale "$scale" --threads "$T" > /dev/null 2>&1
      "$AMVS" fuse "$result/infer/$name" --pair "$scan/pair.txt" \
          --min-views 2 --conf 0.5 --threads "$T" -o "$result/$name.ply" > "$result/$name.fuse.txt"
      "$AMVS" evaluate --cloud "$result/$name.ply" --gt-cloud "$out/clouds/gt/$name.ply" \
          --cap 0.05 --thresholds 0.01 0.02 --threads "$T" --json "$result/$name.json" > /dev/null
    done
    rm -rf "$result/infer"
    touch "$result/done"
    echo "seed$seed/$row: clouds scored"
  done
done
