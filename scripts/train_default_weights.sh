#!/usr/bin/env bash
# Reproduces models/adaptive_mvs_default.pt (model card: models/README.md):
#   0. the corpus: scripts/render_corpus.sh (4 domains x 60 scenes x 24 views at 320x256 with
#      photographs from the wallpaper packages, 5,760 training samples, 384 for validation;
#      about 20 minutes on 2 cores);
#   1. sup: supervised from random weights with the half-resolution refinement, 24,000 steps of
#      160x128 crops (the node's pixel scale), relative L1, each sample's own range widened at
#      random (range_jitter 2) inside 0.25..80 m, Adam 1e-3 on a cosine schedule; about 2 h 10
#      min on 2 cores;
#   2. meta: first-order MAML from stage 1 (k = 3 inner SGD steps on L_self at alpha 1e-4,
#      outer Adam 1e-4 on L_sup of the adapted copy), on the same crops and ranges.
# Every stage is resumable: run the script again after an interruption (Ctrl-C saves the
# state; a stage whose model_last.pt exists and whose summary says it finished is not rerun).
#   scripts/train_default_weights.sh [OUT_DIR]     (default: output/default_weights)
# env: AMVS (build/amvs), THREADS (0 = one per core), CORPUS (an already rendered corpus),
#      STAGES ("sup meta"; add sup_long for the supervised-only baseline: stage 1 continued
#      with supervised steps for the passes of the meta stage; add ctau for the mask-only
#      control: stage 1 with C_tau alone trained on L_self for the meta stage's passes, the
#      depth network fixed; add meta_sgd for meta-learning matched to the online adapter:
#      k = 4 inner steps, BatchNorm frozen, one learned inner rate per tensor, for the
#      adapter's meta_sgd optimiser), SUP_STEPS (24000), META_STEPS (600),
#      META_SGD_STEPS (1500)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=$(realpath -m "${1:-$root/output/default_weights}")
AMVS=${AMVS:-$root/build/amvs}
corpus=$(realpath -m "${CORPUS:-$out/corpus}")
sup_steps=${SUP_STEPS:-24000}
meta_steps=${META_STEPS:-600}
stages=" ${STAGES:-sup meta} "
mkdir -p "$out"
if [ -z "${CORPUS:-}" ]; then
  AMVS=$AMVS THREADS=${THREADS:-0} bash "$root/scripts/render_corpus.sh" "$corpus"
fi
domains=(object-turntable indoor-room outdoor-facades kitchen-clutter)
train=() val=()
for d in "${domains[@]}"; do
  train+=(--train "$corpus/train/$d")
  val+=(--val "$corpus/val/$d")
done
common=("${train[@]}" "${val[@]}" --width 320 --height 256 --crop-width 160 --crop-height 128
        --num-sources 2 --num-depths 64 --depth-sampling inverse_depth --depth-min 0.25
        --depth-max 80 --per-sample-range true --range-jitter 2 --refine true
        --sup-loss relative_l1 --grad-clip 1 --val-samples 64 --seed 1 --threads "${THREADS:-0}")

finished() {  # RUN_DIR: its last invocation reached the configured number of steps
  [ -f "$1/summary.json" ] && /usr/bin/python3 -c "
import json, sys; s = json.load(open(sys.argv[1]))
sys.exit(0 if s.get('steps', -1) >= s.get('iterations', 1 << 62) else 1)" \
    "$1/summary.json"
}
run_stage() {  # NAME train-arguments...
  local name=$1; shift
  local dir=$out/$name
  finished "$dir" && { echo "stage $name: done ($dir)"; return 0; }
  local resume=()
  [ -f "$dir/train_state.pt" ] && resume=(--resume)
  "$AMVS" train "${common[@]}" "$@" --out "$dir" "${resume[@]}"
}

if [[ "$stages" == *" sup "* ]] || [ ! -f "$out/sup/model_last.pt" ]; then
  run_stage sup --mode sup --iterations "$sup_steps" --lr 1e-3 --lr-schedule cosine \
    --val-every 1000 --checkpoint-every 200 --log-every 20 \
    --description "adaptive_mvs default weights v2, stage 1: supervised on the rendered corpus"
fi
if [[ "$stages" == *" meta "* ]]; then
  run_stage meta --mode meta --iterations "$meta_steps" --init "$out/sup/model_last.pt" \
    --meta-k 3 --meta-alpha 1e-4 --val-every 250 --checkpoint-every 50 --log-every 10 \
    --description "adaptive_mvs default weights v2: stage 1 then FOMAML"
  finished "$out/meta" && cp "$out/meta/model_last.pt" "$out/adaptive_mvs_default.pt" &&
    echo "weights: $out/adaptive_mvs_default.pt (copy to models/ to make them the default)"
fi
if [[ "$stages" == *" meta_sgd "* ]]; then
  # The adapter's setting (config/default.yaml: 4 steps per keyframe, BatchNorm frozen, SGD
  # with gradients clipped to norm 1) as the inner loop, each tensor's rate learned from alpha.
  run_stage meta_sgd --mode meta --iterations "${META_SGD_STEPS:-1500}" \
    --init "$out/sup/model_last.pt" --meta-k 4 --meta-alpha 1e-4 --meta-learn-rates true \
    --meta-rate-lr 1e-2 --meta-rate-range 100 --freeze-bn true --val-every 250 \
    --checkpoint-every 50 --log-every 10 \
    --description "adaptive_mvs v2 meta-SGD: stage 1 then first-order MAML with learned inner rates"
  echo "meta-SGD weights: $out/meta_sgd/model_last.pt (adaptation_optimizer: meta_sgd)"
fi
if [[ "$stages" == *" sup_long "* ]]; then
  # The passes of the meta stage (k + 1 forward/backward passes per meta-iteration, plus the
  # outer L_self) as supervised steps at the meta stage's rate.
  run_stage sup_long --mode sup --iterations $((meta_steps * 5)) --lr 1e-4 \
    --init "$out/sup/model_last.pt" --val-every 1000 --checkpoint-every 200 --log-every 20 \
    --description "supervised-only baseline v2: stage 1 then supervised steps for the meta passes"
  echo "supervised-only baseline weights: $out/sup_long/model_last.pt"
fi
if [[ "$stages" == *" ctau "* ]]; then
  # As many steps as sup_long, all on tau.
  run_stage ctau --mode self --confidence-only true --iterations $((meta_steps * 5)) --lr 1e-4 \
    --init "$out/sup/model_last.pt" --val-every 600 --checkpoint-every 200 --log-every 20 \
    --description "mask-only control v2: stage 1, then C_tau alone trained on L_self"
  echo "mask-only control weights: $out/ctau/model_last.pt"
fi
