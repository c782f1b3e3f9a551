#!/usr/bin/env bash
# Reproduces the v3 default weights (models/README.md): the v2 weights trained further on real
# RGB-D sequences beside the rendered corpus, then meta-learned with each real sequence and each
# rendered scene as a task. The sequences are not part of the project: download them from their
# publishers and name the folders (each in the TUM RGB-D layout as published):
#   FR1_XYZ   TUM RGB-D rgbd_dataset_freiburg1_xyz   (CC BY 4.0)
#   FR1_RPY   TUM RGB-D rgbd_dataset_freiburg1_rpy   (CC BY 4.0)
#   ICL0      ICL-NUIM living/office room, trajectory 0, TUM-compatible PNGs: associations.txt,
#             *.gt.freiburg, rgb/, depth/ (CC BY 3.0)
# Stages (each resumable: run the script again after an interruption; a finished stage is kept):
#   0. the rendered corpus (scripts/render_corpus.sh; SCENES per domain, default 60);
#   1. sup: supervised from the v2 weights (INIT), SUP_STEPS steps of 160x128 crops at 320x256,
#      relative L1, each sample's own range widened at random, photometric augmentation
#      (exposure, per-view exposure, white balance, blur, noise), Adam LR on a cosine schedule;
#   2. meta: first-order MAML from stage 1 (k = 3 inner SGD steps on L_self at alpha 1e-4, outer
#      Adam 1e-4 on L_sup), tasks = the real sequences and the rendered scenes, a real sequence
#      drawn META_REAL_WEIGHT times as often as one rendered scene;
#   3. sup_long: the supervised-only control, stage 1 continued with supervised steps for the
#      meta stage's passes (5 per meta-iteration) at its rate.
# The last contiguous frames of every sequence are held out (never trained on) and scored at
# every validation on their own (val_sources.csv), beside the rendered validation scenes.
#   FR1_XYZ=... FR1_RPY=... ICL0=... scripts/train_v3_weights.sh [OUT_DIR]
# env: AMVS (build/amvs), THREADS (0 = one per core), CORPUS (an already rendered corpus),
#      SCENES (60), VAL_SCENES (4), INIT (models/adaptive_mvs_v2.pt), SUP_STEPS (12000),
#      META_STEPS (600), LR (2e-4), VAL_PER_SOURCE (16 validation samples of each source), REAL_WEIGHT (8: how often a real sample is drawn against a
#      rendered one in stage 1), META_REAL_WEIGHT (80), STAGES ("sup meta sup_long"),
#      EXTRA_VAL (more validation sources; default: 7-Scenes 700..999 and TUM fr3/teddy from
#      ../shared/data when present), REAL_TRAIN (the real sequences trained on, any of
#      "xyz rpy icl"; default all three), RANGE_JITTER (2: each end of a sample's depth range
#      widened by a random factor in 1..this), FR1_CAMERA (camera=ros-default: the fr1 intrinsics
#      of the training windows), TRAIN_ARGS (more amvs train options for every stage, e.g.
#      "--freeze-bn true")
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=$(realpath -m "${1:-$root/output/v3_weights}")
AMVS=${AMVS:-$root/build/amvs}
init=$(realpath "${INIT:-$root/models/adaptive_mvs_v2.pt}")
sup_steps=${SUP_STEPS:-12000}
meta_steps=${META_STEPS:-600}
stages=" ${STAGES:-sup meta sup_long} "
for v in FR1_XYZ FR1_RPY ICL0; do
  if [ -z "${!v:-}" ] || [ ! -d "${!v}" ]; then
    echo "train_v3_weights.sh: set $v to the folder of that sequence (see the top of $0)" >&2
    exit 2
  fi
done
corpus=$(realpath -m "${CORPUS:-$out/corpus}")
mkdir -p "$out"
if [ -z "${CORPUS:-}" ]; then
  AMVS=$AMVS THREADS=${THREADS:-0} SCENES=${SCENES:-60} VAL_SCENES=${VAL_SCENES:-4} \
    bash "$root/scripts/render_corpus.sh" "$corpus"
fi

# The real sequences: neighbours by parallax (5..10 degrees at the reference's median depth,
# any frame up to 90 frames = 3 s away), ground truth masked at depth jumps over 5 %, every
# 4th frame a reference. fr1: ROS's default intrinsics, no undistortion (the lowest
# photometric error with the sensor depth and the motion capture, docs/DATASETS.md,
# scripts/photometric_calibration.py). Held out: fr1/xyz from frame 660, fr1/rpy from 570,
# ICL-NUIM from 1260 (about the last 15 %; no training window reaches into them).
sel=min_parallax=5,max_parallax=10,max_frame_gap=90,depth_edges=0.05
# REAL_TRAIN picks which of them are trained on (validation always scores all three): the
# curves against the amount of real data (models/README.md) come from "xyz", "xyz icl" and
# "xyz rpy icl".
real_sequences=" ${REAL_TRAIN:-xyz rpy icl} "
# FR1_CAMERA: how fr1 is read for training (validation keeps ros-default), e.g.
# "camera=fr1,undistort=true" for the published calibration with undistortion.
fr1_camera=${FR1_CAMERA:-camera=ros-default}
real_train() {  # WEIGHT
  [[ "$real_sequences" == *" xyz "* ]] &&
    echo "--train tum:$FR1_XYZ,$fr1_camera,last_frame=639,reference_stride=4,$sel,weight=$1"
  [[ "$real_sequences" == *" rpy "* ]] &&
    echo "--train tum:$FR1_RPY,$fr1_camera,last_frame=549,reference_stride=4,$sel,weight=$1"
  [[ "$real_sequences" == *" icl "* ]] &&
    echo "--train tum:$ICL0,camera=icl-nuim,last_frame=1239,reference_stride=4,$sel,weight=$1"
  return 0
}
real_val=(--val "tum:$FR1_XYZ,camera=ros-default,first_frame=660,reference_stride=6,$sel"
          --val "tum:$FR1_RPY,camera=ros-default,first_frame=570,reference_stride=2,$sel"
          --val "tum:$ICL0,camera=icl-nuim,first_frame=1260,reference_stride=8,$sel")
# Scored at every validation too, never trained on: 7-Scenes redkitchen frames 700..999 and the
# TUM fr3/teddy excerpt, where they are (EXTRA_VAL: other "[FORMAT:]PATH,options" words).
shared=$root/../shared/data
extra_val=()
if [ -z "${EXTRA_VAL+set}" ]; then
  [ -d "$shared/7scenes-redkitchen" ] && extra_val+=(--val \
    "rgbd:$shared/7scenes-redkitchen,first_frame=700,reference_stride=10,color_intrinsics=525/525/320/240")
  [ -d "$shared/tum-fr3-teddy" ] && extra_val+=(--val "tum:$shared/tum-fr3-teddy,reference_stride=6")
else
  for v in $EXTRA_VAL; do extra_val+=(--val "$v"); done
fi
domains=(object-turntable indoor-room outdoor-facades kitchen-clutter)
rendered=() val=()
for d in "${domains[@]}"; do
  rendered+=(--train "$corpus/train/$d")
  val+=(--val "$corpus/val/$d")
done
common=("${rendered[@]}" "${val[@]}" "${real_val[@]}" ${extra_val[@]+"${extra_val[@]}"} --width 320 --height 256 --crop-width 160
        --crop-height 128 --num-sources 2 --num-depths 64 --depth-sampling inverse_depth
        --depth-min 0.25 --depth-max 80 --per-sample-range true --range-jitter "${RANGE_JITTER:-2}" --refine true
        --sup-loss relative_l1 --grad-clip 1 --val-samples-per-source "${VAL_PER_SOURCE:-16}" --seed 3
        --augment-exposure 0.3 --augment-view-exposure 0.05 --augment-white-balance 0.1
        --augment-blur 1.0 --augment-noise 0.02 --threads "${THREADS:-0}")
# shellcheck disable=SC2206
common+=(${TRAIN_ARGS:-})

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
  "$AMVS" train "${common[@]}" "$@" --out "$dir" "${resume[@]}" 2>&1 | tee -a "$out/$name.log"
  return "${PIPESTATUS[0]}"
}

if [[ "$stages" == *" sup "* ]] || [ ! -f "$out/sup/model_last.pt" ]; then
  # shellcheck disable=SC2046
  run_stage sup $(real_train "${REAL_WEIGHT:-8}") --mode sup --init "$init" \
    --iterations "$sup_steps" --lr "${LR:-2e-4}" --lr-schedule cosine --val-every 500 \
    --checkpoint-every 200 --log-every 20 \
    --description "adaptive_mvs default weights v3, stage 1: v2 trained on real sequences and the rendered corpus"
fi
if [[ "$stages" == *" meta "* ]]; then
  # shellcheck disable=SC2046
  run_stage meta $(real_train "${META_REAL_WEIGHT:-80}") --mode meta \
    --init "$out/sup/model_last.pt" --iterations "$meta_steps" --meta-k 3 --meta-alpha 1e-4 \
    --val-every 100 --checkpoint-every 25 --log-every 10 \
    --description "adaptive_mvs default weights v3: stage 1 then FOMAML over real and rendered tasks"
  finished "$out/meta" && cp "$out/meta/model_last.pt" "$out/adaptive_mvs_default.pt" &&
    echo "weights: $out/adaptive_mvs_default.pt (copy to models/ to make them the default)"
fi
if [[ "$stages" == *" sup_long "* ]]; then
  # shellcheck disable=SC2046
  run_stage sup_long $(real_train "${REAL_WEIGHT:-8}") --mode sup \
    --init "$out/sup/model_last.pt" --iterations $((meta_steps * 5)) --lr 1e-4 \
    --val-every 500 --checkpoint-every 200 --log-every 20 \
    --description "supervised-only control v3: stage 1 then supervised steps for the meta passes"
  echo "supervised-only control: $out/sup_long/model_last.pt"
fi
