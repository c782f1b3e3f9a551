#!/usr/bin/env bash
# Reproduces models/adaptive_mvs_default.pt: renders the three source domains (low-light-noisy
# is held out), trains supervised for 750 steps, then meta-trains (first-order MAML) for 150
# meta-iterations from there. About 35 + 20 minutes on one core of this 2-core machine.
#   scripts/train_default_weights.sh [OUT_DIR]     (default: output/default_weights)
# env: AMVS (build/amvs), THREADS (1; the figures in models/README.md were made with 1),
#      STAGES ("sup meta"; add sup_long for the supervised-only baseline of docs/RESULTS.md:
#      600 more supervised steps from stage 1 at 1e-4, the forward/backward passes of the 150
#      meta-iterations). A stage whose model_last.pt exists is not rerun.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root/output/default_weights}
AMVS=${AMVS:-$root/build/amvs}
data=$out/data
if [ ! -f "$data/.complete" ]; then
  for d in object-turntable indoor-room outdoor-facades; do
    "$AMVS" render --domain $d --scenes 6 --seed 0 --views 16 --width 320 --height 256 --out "$data/train/$d" --threads 1
    "$AMVS" render --domain $d --scenes 2 --seed 100 --views 16 --width 320 --height 256 --out "$data/val/$d" --threads 1
  done
  touch "$data/.complete"
fi
common=(--width 160 --height 128 --num-depths 64 --depth-sampling inverse_depth --depth-min 0.3
        --depth-max 20 --threads "${THREADS:-1}" --val-samples 24 --seed 1)
train=(--train "$data/train/object-turntable" --train "$data/train/indoor-room"
       --train "$data/train/outdoor-facades")
val=(--val "$data/val/object-turntable" --val "$data/val/indoor-room" --val "$data/val/outdoor-facades")
stages=" ${STAGES:-sup meta} "
stage_needed() { [[ "$stages" == *" $1 "* ]] && [ ! -f "$out/$1/model_last.pt" ]; }
if stage_needed sup || { [[ "$stages" != *" sup "* ]] && [ ! -f "$out/sup/model_last.pt" ]; }; then
  "$AMVS" train --mode sup "${train[@]}" "${val[@]}" "${common[@]}" --iterations 750 --lr 1e-3 \
    --val-every 250 --checkpoint-every 250 --out "$out/sup"
fi
if stage_needed meta; then
  "$AMVS" train --mode meta "${train[@]}" "${val[@]}" "${common[@]}" --iterations 150 \
    --val-every 25 --checkpoint-every 25 --log-every 5 --init "$out/sup/model_last.pt" \
    --description "adaptive_mvs default weights: sup 750 steps then FOMAML" --out "$out/meta"
  cp "$out/meta/model_last.pt" "$out/adaptive_mvs_default.pt"
  echo "weights: $out/adaptive_mvs_default.pt (copy to models/ to make them the default)"
fi
if stage_needed sup_long; then
  "$AMVS" train --mode sup "${train[@]}" "${val[@]}" "${common[@]}" --iterations 600 --lr 1e-4 \
    --val-every 100 --checkpoint-every 100 --log-every 10 --init "$out/sup/model_last.pt" \
    --description "supervised-only baseline: sup 750 steps at 1e-3 then 600 at 1e-4" --out "$out/sup_long"
  echo "supervised-only baseline weights: $out/sup_long/model_last.pt"
fi
