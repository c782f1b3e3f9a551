#!/usr/bin/env bash
# The ablation of the paper's Table 2 on synthetic domains, end to end:
#   sources  object-turntable, indoor-room, outdoor-facades  (pre-training / meta-training)
#   target   TARGET (default low-light-noisy): 4 scans for self-supervised fine-tuning, 3 other
#            scans with ground truth for evaluation (never seen in training)
# Rows (same compute per row: PT_PASSES forward+backward passes of pre-training, a meta-iteration
# counting as k+1 passes; then FT_STEPS fine-tuning steps):
#   self_only    Self on the target only (PT_PASSES + FT_STEPS steps, from scratch)
#   self_pt      Self PT on the sources + Self FT
#   sup_pt       Sup PT + Self FT
#   meta_nomask  Meta PT without confidence mask + Self FT
#   meta         Meta PT + Self FT
# Usage: scripts/ablation.sh [OUT_DIR] (default output/ablation); env: SEEDS ("1 2"),
# PT_PASSES (240), FT_STEPS (40), WIDTH/HEIGHT (160x128), DEPTHS (16), THREADS (1), AMVS, DATA
# (an existing render of the same commands, skips rendering), TARGET (low-light-noisy; any
# domain of `amvs render --list-domains` but the three sources), K (3, inner steps of a
# meta-iteration), ROWS (all five: "self_only self sup meta_nomask meta").
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root/output/ablation}
AMVS=${AMVS:-$root/build/amvs}
SEEDS=${SEEDS:-"1 2"}
PT_PASSES=${PT_PASSES:-240}
FT_STEPS=${FT_STEPS:-40}
WIDTH=${WIDTH:-160}
HEIGHT=${HEIGHT:-128}
DEPTHS=${DEPTHS:-16}
THREADS=${THREADS:-1}
K=${K:-3}
TARGET=${TARGET:-low-light-noisy}
ROWS=${ROWS:-"self_only self sup meta_nomask meta"}
case " object-turntable indoor-room outdoor-facades " in
  *" $TARGET "*) echo "TARGET=$TARGET is a source domain; hold out another one" >&2; exit 2;;
esac
want() { case " $ROWS " in *" $1 "*) return 0;; *) return 1;; esac; }
META_ITERS=$((PT_PASSES / (K + 1)))
data=${DATA:-$out/data}
mkdir -p "$out"

if [ -z "${DATA:-}" ] && [ ! -f "$data/.complete" ]; then
  echo "== rendering the domains into $data"
  for d in object-turntable indoor-room outdoor-facades; do
    "$AMVS" render --domain $d --scenes 6 --seed 0 --views 16 --width 320 --height 256 --out "$data/train/$d"
    "$AMVS" render --domain $d --scenes 2 --seed 100 --views 16 --width 320 --height 256 --out "$data/val/$d"
  done
  "$AMVS" render --domain "$TARGET" --scenes 4 --seed 0 --views 16 --width 320 --height 256 --out "$data/target_ft"
  "$AMVS" render --domain "$TARGET" --scenes 3 --seed 100 --views 16 --width 320 --height 256 --out "$data/target_eval"
  echo "$TARGET" > "$data/target_domain"
  touch "$data/.complete"
fi

common=(--width "$WIDTH" --height "$HEIGHT" --num-depths "$DEPTHS" --depth-sampling uniform_depth
        --threads "$THREADS" --val-samples 24 --log-every 50 --checkpoint-every 0)
sources=(--train "$data/train/object-turntable" --train "$data/train/indoor-room"
         --train "$data/train/outdoor-facades")
source_val=(--val "$data/val/object-turntable" --val "$data/val/indoor-room"
            --val "$data/val/outdoor-facades")
target=(--train "$data/target_ft" --val "$data/target_eval")

run() {  # run NAME ARGS...: skipped when its summary exists (the script resumes where it stopped)
  local name=$1; shift
  # Done when its summary says all steps ran (an interrupted run also writes a summary).
  if [ -f "$out/$name/summary.json" ] && /usr/bin/python3 -c "import json, sys
s = json.load(open(sys.argv[1])); sys.exit(0 if s['steps'] >= s['iterations'] else 1)" \
      "$out/$name/summary.json"; then
    echo "== $name: done before"; return
  fi
  echo "== $name"
  mkdir -p "$(dirname "$out/$name")"
  local t0=$(date +%s)
  local resume=()
  [ -f "$out/$name/train_state.pt" ] && resume=(--resume)  # a run stopped part-way continues
  "$AMVS" train "$@" "${resume[@]}" --out "$out/$name" >> "$out/$name.log" 2>&1 || { echo "$name failed, see $out/$name.log"; tail -5 "$out/$name.log"; exit 1; }
  echo "   $(( $(date +%s) - t0 )) s, $(grep 'last validation' "$out/$name.log" | tail -1 || true)"
}

for seed in $SEEDS; do
  s="--seed $seed"
  want self_only && run "seed$seed/self_only" --mode self "${target[@]}" "${common[@]}" $s \
      --iterations $((PT_PASSES + FT_STEPS)) --lr 1e-3 --val-every 0
  want self && run "seed$seed/self_pt" --mode self "${sources[@]}" "${source_val[@]}" \
      "${common[@]}" $s --iterations "$PT_PASSES" --lr 1e-3 --val-every 0
  want sup && run "seed$seed/sup_pt" --mode sup "${sources[@]}" "${source_val[@]}" \
      "${common[@]}" $s --iterations "$PT_PASSES" --lr 1e-3 --val-every 0
  want meta_nomask && run "seed$seed/meta_nomask_pt" --mode meta --use-confidence-mask false \
      --meta-k "$K" "${sources[@]}" "${source_val[@]}" "${common[@]}" $s \
      --iterations "$META_ITERS" --lr 1e-3 --val-every 0
  want meta && run "seed$seed/meta_pt" --mode meta --meta-k "$K" "${sources[@]}" \
      "${source_val[@]}" "${common[@]}" $s --iterations "$META_ITERS" --lr 1e-3 --val-every 0
  for row in self sup meta_nomask meta; do
    want $row || continue
    mask=true; [ $row = meta_nomask ] && mask=false
    run "seed$seed/${row}_ft" --mode finetune --init "$out/seed$seed/${row}_pt/model_last.pt" \
        --use-confidence-mask $mask "${target[@]}" "${common[@]}" $s --iterations "$FT_STEPS" \
        --lr 1e-4 --val-every 0
  done
done
/usr/bin/python3 "$root/scripts/ablation_table.py" "$out" --seeds $SEEDS | tee "$out/table.md"
