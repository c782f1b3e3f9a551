#!/usr/bin/env bash
# Real-data check of a checkpoint on a 7-Scenes sequence: depth error against the sensor depth
# (re-projected into the colour camera) on held-out frames 600..999, before and after
# self-supervised fine-tuning (tau frozen) on frames 0..599 of the same sequence.
#   scripts/eval_7scenes.sh SEQUENCE_DIR [OUT_DIR]
# env: MODEL (models/adaptive_mvs_default.pt), WIDTH/HEIGHT (160x128), DEPTHS (64),
#      STEPS (150), LR (1e-5), FREEZE_BN (true), THREADS (0 = all cores), AMVS
# The summary is in OUT_DIR/summary.json: first_validation = before, last_validation = after.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
seq=${1:?usage: scripts/eval_7scenes.sh SEQUENCE_DIR [OUT_DIR]}
out=${2:-$root/output/7scenes}
AMVS=${AMVS:-$root/build/amvs}
MODEL=${MODEL:-$root/models/adaptive_mvs_default.pt}
k=color_intrinsics=525/525/320/240  # 7-Scenes colour camera (the files give the depth camera's)
"$AMVS" train --mode finetune --init "$MODEL" \
  --train "rgbd:$seq,last_frame=599,reference_stride=5,$k" \
  --val "rgbd:$seq,first_frame=600,reference_stride=10,$k" \
  --width "${WIDTH:-160}" --height "${HEIGHT:-128}" --num-depths "${DEPTHS:-64}" \
  --depth-sampling inverse_depth --depth-min 0.3 --depth-max 20 \
  --iterations "${STEPS:-150}" --lr "${LR:-1e-5}" --freeze-bn "${FREEZE_BN:-true}" \
  --val-samples 0 --val-every 50 --checkpoint-every 0 --log-every 10 \
  --abs-thresholds 0.05,0.1,0.2 --threads "${THREADS:-0}" --out "$out"
