#!/usr/bin/env bash
# The real-data results of docs/RESULTS.md on a 7-Scenes sequence (../shared/data/7scenes-redkitchen):
# adaptation sees frames 0..ADAPT_LAST (default 699), the depth is scored on the frames after it
# (every 10th of 700..999 a reference with 4 sources within 40 frames) against the Kinect depth
# re-projected into the colour camera. Rows: the ZNCC plane-sweep baseline; the default weights
# without adaptation; after `amvs adapt-bag` (offline, every keyframe); after a live
# replay at real time (demo.launch: replay.launch plus a recorder); and the supervised-only base weights before and after
# adapt-bag. Then the maps of the adaptation bag against a cloud back-projected from the Kinect
# depth (accuracy, completeness, F-score at 2 and 5 cm).
#   scripts/results_7scenes.sh [SEQUENCE] [OUT]  (defaults: ../shared/data/7scenes-redkitchen,
#                                                 output/results_7scenes)
# env: SUP_WEIGHTS (supervised-only base weights; default models/adaptive_mvs_sup_only.pt, which
#      STAGES="sup sup_long" scripts/train_default_weights.sh reproduces; the rows are skipped
#      without it), ADAPT_ARGS (more amvs adapt-bag options, e.g. --config F --set k=v), STEPS ("bags eval adapt live sup maps": the stages to run; a stage
#      whose results exist is not rerun), AMVS (build/amvs)
# Writes OUT/table.md (printed at the end) and OUT/<row>/ with the raw outputs.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
seq=$(realpath "${1:-$root/../shared/data/7scenes-redkitchen}")
out=$(realpath -m "${2:-$root/output/results_7scenes}")
AMVS=${AMVS:-$root/build/amvs}
SUP_WEIGHTS=${SUP_WEIGHTS:-$root/models/adaptive_mvs_sup_only.pt}
steps=" ${STEPS:-bags eval adapt live sup maps} "
adapt_last=${ADAPT_LAST:-699}
default_model=$root/models/adaptive_mvs_default.pt
k=(--color-intrinsics 525 525 320 240)
mkdir -p "$out"
export PATH=/usr/bin:$PATH
want() { [[ "$steps" == *" $1 "* ]]; }
log() { echo "== $(date +%H:%M:%S) $* =="; }

bag=$out/adapt_0_${adapt_last}.bag
if want bags && [ ! -f "$bag" ]; then
  log "bag of frames 0..$adapt_last (amvs make-bag)"
  "$AMVS" make-bag "$seq" -o "$bag" "${k[@]}" --last-frame "$adapt_last" --with-depth \
    --compression lz4 --force
fi

# Depth of the held-out frames with a checkpoint (or --method zncc), scored against the Kinect.
eval_split() {  # NAME [infer options...]
  local name=$1; shift
  local dir=$out/eval/$name
  [ -f "$dir/metrics.json" ] && return 0
  log "held-out frames $((adapt_last + 1))..999: $name"
  rm -rf "$dir"
  "$AMVS" infer "$seq" --format rgbd "${k[@]}" -o "$dir" --first-frame $((adapt_last + 1)) \
    --ref-stride 10 --num-sources 4 --max-frame-gap 40 --max-width 320 --max-height 256 \
    --num-depths 64 --depth-sampling inverse_depth --depth-min 0.3 --depth-max 20 --no-images "$@"
  local scene
  scene=$(basename "$(dirname "$(find "$dir" -name pair.txt | head -1)")")
  "$AMVS" evaluate --depth-dir "$dir/$scene/depth_est" --gt-depth-dir "$dir/$scene/depth_gt" \
    --abs-thresholds 0.05 0.1 0.2 --json "$dir/metrics.json.tmp"
  mv "$dir/metrics.json.tmp" "$dir/metrics.json"
}

if want eval; then
  eval_split zncc --method zncc
  eval_split default -c "$default_model"
fi

adapt_bag() {  # NAME CHECKPOINT [adapt-bag options...]
  local name=$1 ckpt=$2; shift 2
  [ -f "$out/$name/summary.json" ] && return 0
  log "amvs adapt-bag over frames 0..$adapt_last: $name"
  # shellcheck disable=SC2086
  "$AMVS" adapt-bag "$bag" -o "$out/$name" -c "$ckpt" --force --no-images ${ADAPT_ARGS:-} "$@"
}

if want adapt; then
  adapt_bag adapt_bag_default "$default_model"
  eval_split adapt_bag_default -c "$out/adapt_bag_default/adapted.pt"
fi

if want live; then
  if [ ! -f "$out/live_default/metrics.json" ]; then
    log "live: the mapping node on the bag replayed at real time, adaptation on (demo.launch)"
    set +u
    # shellcheck disable=SC1091
    source "$root/build/devel/setup.bash"
    set -u
    export ROS_PACKAGE_PATH="$root${ROS_PACKAGE_PATH:+:$ROS_PACKAGE_PATH}"
    export ROS_MASTER_URI=http://localhost:$((11800 + RANDOM % 100))
    export ROS_HOME=$out/live_default/ros_home
    mkdir -p "$ROS_HOME"
    # demo.launch = replay.launch's node and player plus the recorder, which waits for the node
    # to finish the bag, saves map and weights through the services and logs ~adaptation; the
    # node runs with config/default.yaml unchanged (demo_config is the same file).
    roslaunch adaptive_mvs demo.launch bag:="$bag" out:="$out/live_default" rate:=1.0 \
      demo_config:="$root/config/default.yaml" label:="7-Scenes live, adaptation on" \
      2>&1 | tee "$out/live_default/roslaunch.log" | grep "demo_recorder" | tail -5
  fi
  [ -f "$out/live_default/weights.pt" ] || { echo "results_7scenes.sh: the live run saved no weights" >&2; exit 1; }
  eval_split live_default -c "$out/live_default/weights.pt"
fi

if want sup; then
  if [ -f "$SUP_WEIGHTS" ]; then
    eval_split sup_only -c "$SUP_WEIGHTS"
    adapt_bag adapt_bag_sup_only "$SUP_WEIGHTS"
    eval_split adapt_bag_sup_only -c "$out/adapt_bag_sup_only/adapted.pt"
  else
    echo "results_7scenes.sh: no supervised-only weights at $SUP_WEIGHTS: sup rows skipped"
  fi
fi

if want maps; then
  gt=$out/kinect_gt_0_${adapt_last}.ply
  [ -f "$gt" ] || /usr/bin/python3 "$root/scripts/rgbd_gt_cloud.py" "$seq" "$gt" --last "$adapt_last" \
    --stride 5 --pixel-stride 2 --voxel 0.01
  adapt_bag adapt_bag_default_noadapt "$default_model" --no-adapt
  for run in adapt_bag_default_noadapt adapt_bag_default live_default adapt_bag_sup_only; do
    [ -f "$out/$run/map.ply" ] || continue
    [ -f "$out/$run/map_metrics.json" ] && continue
    log "map of $run vs the Kinect cloud"
    "$AMVS" evaluate --cloud "$out/$run/map.ply" --gt-cloud "$gt" --thresholds 0.02 0.05 \
      --cap 0.2 --json "$out/$run/map_metrics.json"
  done
fi

/usr/bin/python3 "$root/scripts/results_table.py" "$out" | tee "$out/table.md"
