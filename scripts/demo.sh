#!/usr/bin/env bash
# The main job on its built-in default, through the live ROS code path:
#   1. build (scripts/build.sh);
#   2. render a robot-like RGB-D sequence of a domain the default weights never saw
#      (warehouse-aisle) and write it as a bag with its exact ground-truth depth (amvs make-bag);
#   3. start a ROS master and replay the bag into the mapping node with the default weights
#      (roslaunch adaptive_mvs demo.launch), once with online adaptation and once without; each
#      run ends by itself and leaves its map, weights, depth/confidence strip, adaptation log and
#      plot in OUT/adapt_on and OUT/adapt_off;
#   4. pass every keyframe of the same bag through the default and the adapted weights offline
#      (amvs adapt-bag --no-adapt) and write OUT/summary.md: depth error against the ground truth
#      with adaptation on vs off, keyframes per second, where each file is.
#   scripts/demo.sh [OUT_DIR] [--rviz]       (default OUT_DIR: output/demo)
# env: DEMO_VIEWS (90), DEMO_RATE (replay rate, 1.0), DEMO_DOMAIN (warehouse-aisle; also
#      low-light-noisy, the other domain the default weights never saw)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
out=$root/output/demo
rviz=false
for a in "$@"; do
  case "$a" in
    --rviz|rviz:=true) rviz=true ;;
    -h|--help) sed -n 2,16p "$0"; exit 0 ;;
    -*) echo "demo.sh: unknown option $a (try --help)" >&2; exit 2 ;;
    *) out=$(realpath -m "$a") ;;
  esac
done
domain=${DEMO_DOMAIN:-warehouse-aisle}
views=${DEMO_VIEWS:-90}
rate=${DEMO_RATE:-1.0}
t0=$(date +%s)

bash scripts/build.sh
amvs="$root/build/amvs"
# shellcheck source=ros_env.sh
source "$root/scripts/ros_env.sh"

mkdir -p "$out"
seq_dir=$out/sequence/${domain}_7
bag=$out/sequence.bag
echo "== 1/4 rendering $views frames of a $domain robot sequence (seed 7) =="
if [ ! -f "$bag" ]; then
  "$amvs" render --domain "$domain" --format rgbd --views "$views" --stride 3 --width 320 \
    --height 256 --seed 7 --out "$out/sequence"
  "$amvs" make-bag "$seq_dir" -o "$bag" --with-depth --rate 3 --force
else
  echo "   (reusing $bag)"
fi

# Our own master on its own port, so that a master the user already runs is left alone.
port=$((11400 + RANDOM % 400))
export ROS_MASTER_URI=http://localhost:$port
export ROS_HOME=$out/ros_home
mkdir -p "$ROS_HOME"
echo "== 2/4 starting a ROS master on port $port =="
roscore -p "$port" >"$out/roscore.log" 2>&1 &
roscore_pid=$!
trap 'kill $roscore_pid 2>/dev/null; wait $roscore_pid 2>/dev/null || true' EXIT
for _ in $(seq 100); do rosnode list >/dev/null 2>&1 && break; sleep 0.2; done
rosnode list >/dev/null 2>&1 || { echo "demo.sh: the ROS master did not start (see $out/roscore.log)" >&2; exit 1; }

for mode in on off; do
  enabled=$([ $mode = on ] && echo true || echo false)
  echo "== 3/4 mapping node on the replayed bag, adaptation $mode (roslaunch adaptive_mvs demo.launch) =="
  rm -rf "$out/adapt_$mode"
  roslaunch adaptive_mvs demo.launch bag:="$bag" out:="$out/adapt_$mode" adaptation:=$enabled \
    label:="adaptation $mode" rate:="$rate" rviz:=$rviz
  [ -f "$out/adapt_$mode/metrics.json" ] || {
    echo "demo.sh: the run with adaptation $mode left no metrics.json (node log: $ROS_HOME/log)" >&2; exit 1; }
done

echo "== 4/4 every keyframe of the bag offline: default vs adapted weights (amvs adapt-bag --no-adapt) =="
sets=(--set max_input_width=320 --set max_input_height=256 --set depth_upsample_factor=4 --threads 0)
"$amvs" adapt-bag "$bag" -o "$out/offline_default" --no-adapt --force --no-images "${sets[@]}"
"$amvs" adapt-bag "$bag" -o "$out/offline_adapted" --no-adapt --force --no-images "${sets[@]}" \
  -c "$out/adapt_on/weights.pt"

for mode in on off; do
  /usr/bin/python3 scripts/render_cloud.py "$out/adapt_$mode/map.ply" "$out/adapt_$mode/map.png" \
    --title "$domain: the node's fused map, adaptation $mode" || true
done

/usr/bin/python3 scripts/demo_summary.py "$out" --domain "$domain" \
  --wall-seconds $(( $(date +%s) - t0 ))
