#!/usr/bin/env bash
# Crash safety: kills `amvs train`, `amvs adapt-bag` and `amvs make-bag` with SIGKILL at random
# moments, RUNS times each, and after every kill checks that every file at a final path is
# complete and loadable (`amvs check`; bags with Python's rosbag), and that a file which was
# complete before the kill still is (the previous version, where a write was interrupted).
# Training is resumed from what the kill left (--resume), so each kill also tests a resume.
#   scripts/crash_safety.sh [--runs N] [--targets "train adapt-bag make-bag"] [OUT]
# OUT (default output/crash_safety) gets one log per target and summary.md, the table for
# docs/RELIABILITY.md. Exit code 1 when any check failed.
# env: AMVS (build/amvs), SEED (random moments; default 1)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
AMVS=${AMVS:-$root/build/amvs}
runs=50 targets="train adapt-bag make-bag" out=""
while [ $# -gt 0 ]; do
  case $1 in
    --runs) runs=$2; shift 2 ;;
    --targets) targets=$2; shift 2 ;;
    -h|--help) sed -n 2,10p "$0"; exit 0 ;;
    -*) echo "crash_safety.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) out=$1; shift ;;
  esac
done
out=$(realpath -m "${out:-$root/output/crash_safety}")
[ -x "$AMVS" ] || { echo "crash_safety.sh: no amvs at $AMVS (build first: scripts/build.sh)" >&2; exit 1; }
export PATH=/usr/bin:$PATH
RANDOM=${SEED:-1}
mkdir -p "$out"
data="$out/data"
weights="$root/models/adaptive_mvs_default.pt"

# Inputs, made once: an MVSNet-layout scan for training, an RGB-D sequence and its bag.
if [ ! -f "$data/ready" ]; then
  rm -rf "$data" && mkdir -p "$data"
  "$AMVS" render --domain indoor-room --format mvsnet --views 8 --width 96 --height 64 \
    --threads 1 --out "$data/mvs" >"$data/log.txt" 2>&1
  "$AMVS" render --domain indoor-room --format rgbd --views 24 --width 160 --height 128 \
    --threads 1 --out "$data/rgbd" >>"$data/log.txt" 2>&1
  "$AMVS" make-bag "$data/rgbd/indoor-room_0" -o "$data/sequence.bag" --with-depth \
    >>"$data/log.txt" 2>&1
  touch "$data/ready"
fi
scan=$(find "$data/mvs" -mindepth 1 -maxdepth 1 -type d | head -1)

check_bag() {  # BAG -> 0 when rosbag reads every message
  /usr/bin/python3 - "$1" <<'EOF' 2>&1
import sys, rosbag
with rosbag.Bag(sys.argv[1]) as b:
    n = sum(1 for _ in b.read_messages())
    assert n > 0, "no messages"
print("bag of %d messages" % n)
EOF
}

# Checks every file at a final path under DIR (temporary files are skipped and counted);
# prints one line per failure. Sets $checked and $leftover.
check_tree() {
  local dir=$1 files=() f
  checked=0 leftover=0
  while IFS= read -r -d '' f; do
    case $(basename "$f") in
      *.tmp[0-9]*|*.tmp.*|*.tmp) leftover=$((leftover + 1)); continue ;;
    esac
    case $f in
      *.pt|*.ply|*.pfm|*.json|*.csv|*.yaml|*.png) files+=("$f") ;;
      *.bag) checked=$((checked + 1)); check_bag "$f" >/dev/null || echo "BAD  $f: not a readable bag" ;;
    esac
  done < <(find "$dir" -type f -print0)
  checked=$((checked + ${#files[@]}))
  [ ${#files[@]} -eq 0 ] || "$AMVS" check -q "${files[@]}" | grep '^BAD' || true
}

# Runs CMD... in the background and kills it with SIGKILL after a random delay in
# [min_s, max_s); returns 0 when it was killed, 1 when it had ended by itself.
kill_at_random() {
  local min_s=$1 max_s=$2; shift 2
  "$@" >"$out/last_run.log" 2>&1 &
  local pid=$! span=$(( (max_s - min_s) * 1000 ))
  local delay_ms=$(( min_s * 1000 + (RANDOM * 32768 + RANDOM) % span ))
  local waited=0
  while [ $waited -lt $delay_ms ] && kill -0 $pid 2>/dev/null; do
    sleep 0.05; waited=$((waited + 50))
  done
  if kill -9 $pid 2>/dev/null; then wait $pid 2>/dev/null || true; kill_ms=$delay_ms; return 0; fi
  wait $pid 2>/dev/null || true
  kill_ms=$delay_ms
  return 1
}

# The node target: a master of its own, the node replaying the bag in a loop (sim time), and a
# client that calls ~save_map and ~save_weights one after the other, as fast as they answer.
node_setup() {
  [ -n "${node_ready:-}" ] && return 0
  [ -x "$root/build/devel/lib/adaptive_mvs/mapping" ] || {
    echo "crash_safety.sh: the node target needs the catkin build (scripts/build.sh)" >&2; exit 1; }
  set +u
  # shellcheck disable=SC1091
  source "$root/scripts/ros_env.sh"
  set -u
  export ROS_MASTER_URI=http://127.0.0.1:11511 ROS_HOSTNAME=127.0.0.1
  roscore -p 11511 >"$out/roscore.log" 2>&1 &
  roscore_pid=$!
  trap 'kill $roscore_pid 2>/dev/null || true' EXIT
  for _ in $(seq 1 100); do rosparam list >/dev/null 2>&1 && break; sleep 0.2; done
  rosparam set /use_sim_time true
  node_ready=1
}
node_run() {  # WORK: one run of the node, its saves going to WORK/map.ply and WORK/weights.pt
  local w=$1
  rosparam load "$root/config/default.yaml" /adaptive_mvs
  rosparam set /adaptive_mvs/model_path "$weights"
  rosparam set /adaptive_mvs/map_path "$w/map.ply"
  rosparam set /adaptive_mvs/weights_path "$w/weights.pt"
  rosparam set /adaptive_mvs/save_on_shutdown false
  rosparam set /adaptive_mvs/max_input_width 160
  rosparam set /adaptive_mvs/max_input_height 128
  rosparam set /adaptive_mvs/inference_threads 1
  rosparam set /adaptive_mvs/adaptation_threads 1
  rosparam set /adaptive_mvs/keyframe_min_translation 0.03
  rosbag play --clock --loop -q "$data/sequence.bag" >/dev/null 2>&1 &
  /usr/bin/python3 "$root/scripts/save_client.py" /adaptive_mvs >"$w/client.log" 2>&1 &
  exec "$root/build/devel/lib/adaptive_mvs/mapping" __name:=adaptive_mvs image:=/camera/image_raw
}

failures=0 rows=()
for target in $targets; do
  log="$out/$target.log"
  : >"$log"
  work="$out/$target"
  rm -rf "$work" && mkdir -p "$work"
  bad=0 killed=0 ended=0 total_checked=0 total_leftover=0 saves=0
  echo "== $(date +%T) $target: $runs kills =="
  for i in $(seq 1 "$runs"); do
    before=()
    case $target in
      train)
        args=(train --mode sup --train "$scan" --val "$scan" --width 96 --height 64 --num-depths 16
              --depth-sampling uniform_depth --threads 1 --val-samples 2 --val-every 5
              --log-every 1 --checkpoint-every 1 --iterations 100000 --out "$work/run")
        [ -f "$work/run/train_state.pt" ] && args+=(--resume)
        mapfile -t before < <(find "$work" -type f ! -name '*.tmp*' | sort)
        if kill_at_random 2 14 "$AMVS" "${args[@]}"; then killed=$((killed + 1)); else ended=$((ended + 1)); fi
        ;;
      adapt-bag)
        rm -rf "$work/run"
        if kill_at_random 2 40 "$AMVS" adapt-bag "$data/sequence.bag" -o "$work/run" -c "$weights" \
             --threads 1 --device cpu --set max_input_width=160 --set max_input_height=128 \
             --set keyframe_min_translation=0.03 --set adaptation_validate_every=2; then
          killed=$((killed + 1)); else ended=$((ended + 1)); fi
        ;;
      make-bag)
        # The same output each time: a complete bag from an earlier run must survive the kill.
        mapfile -t before < <(find "$work" -type f -name '*.bag' ! -name '*.tmp*' | sort)
        if kill_at_random 0 2 "$AMVS" make-bag "$data/rgbd/indoor-room_0" -o "$work/out.bag" \
             --with-depth --force; then killed=$((killed + 1)); else ended=$((ended + 1)); fi
        ;;
      node)
        node_setup
        # The map and weights saved by the runs before must stay complete through the kill.
        mapfile -t before < <(find "$work" -type f \( -name map.ply -o -name weights.pt \) | sort)
        # Temporaries of earlier kills were counted then: count each kill's own.
        find "$work" -type f -name '*.tmp*' -delete
        # node_run ends by exec-ing the node: the kill hits the node itself.
        if kill_at_random 5 20 node_run "$work"; then killed=$((killed + 1)); else ended=$((ended + 1)); fi
        pkill -f "rosbag play --clock --loop -q $data/sequence.bag" 2>/dev/null || true
        pkill -f "save_client.py /adaptive_mvs" 2>/dev/null || true
        sleep 0.5
        n=$(cat "$work/client.log" 2>/dev/null | grep -c ': saved' || true)
        saves=$((saves + ${n:-0}))
        ;;
      *) echo "crash_safety.sh: unknown target $target" >&2; exit 2 ;;
    esac
    check_tree "$work" >"$out/problems.txt"
    problems=$(cat "$out/problems.txt")
    for f in "${before[@]}"; do
      [ -f "$f" ] || problems+=$'\n'"LOST $f (complete before the kill, gone after it)"
    done
    total_checked=$((total_checked + checked)); total_leftover=$((total_leftover + leftover))
    if [ -n "${problems//[$'\n']/}" ]; then
      bad=$((bad + 1))
      echo "run $i (kill at ${kill_ms} ms): FAILED$problems" | tee -a "$log"
      cp "$out/last_run.log" "$out/$target.run$i.log"
    else
      echo "run $i (kill at ${kill_ms} ms): $checked files complete, $leftover temporary left" >>"$log"
    fi
  done
  if [ "$target" = train ] && [ -f "$work/run/train_state.pt" ]; then
    # After all the kills the run still resumes and finishes.
    step=$("$AMVS" check "$work/run/train_state.pt" | sed -n 's/.*at step \([0-9]*\).*/\1/p')
    if "$AMVS" train --mode sup --train "$scan" --val "$scan" --width 96 --height 64 --num-depths 16 \
         --depth-sampling uniform_depth --threads 1 --val-samples 2 --val-every 5 --log-every 1 \
         --checkpoint-every 1 --iterations $((step + 1)) --out "$work/run" --resume >>"$log" 2>&1; then
      echo "resume after the last kill: step $step -> $((step + 1)), finished" | tee -a "$log"
    else
      bad=$((bad + 1)); echo "resume after the last kill FAILED (see $log)" | tee -a "$log"
    fi
  fi
  echo "   $target: $killed killed, $ended ended before the kill, $bad with problems; $total_checked file checks, $total_leftover temporary files left by kills"
  [ "$target" = node ] && echo "   node: $saves saves answered before the kills"
  rows+=("| $target | $runs | $killed | $total_checked | $total_leftover | $bad |")
  failures=$((failures + bad))
done

{
  echo "crash safety run of $(date -u +%FT%TZ), seed ${SEED:-1}"
  echo
  echo "| target | runs | killed mid-run | files checked after the kills | temporary files left | runs with a damaged or lost file |"
  echo "|---|---|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
} >"$out/summary.md"
cat "$out/summary.md"
[ $failures -eq 0 ] || { echo "crash_safety.sh: $failures run(s) left a damaged or lost file (logs in $out)" >&2; exit 1; }
