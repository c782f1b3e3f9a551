#!/usr/bin/env bash
# A screenshot of rviz (launch/rviz.launch, config/adaptive_mvs.rviz) while the mapping node
# builds a map from a replayed bag (launch/demo.launch with rviz), on a virtual screen (Xvfb).
#   scripts/rviz_screenshot.sh BAG OUT.png [--size 1366x768] [--after SECONDS]
# BAG: a bag with depth (amvs make-bag --with-depth), e.g. output/demo/sequence.bag from
# scripts/demo.sh. The picture is taken SECONDS (default 25; the demo bag lasts 30 s) after the bag starts playing.
# KEEP_WORK=1 keeps the launch, rviz and ROS logs (printed where).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
[ $# -ge 2 ] || { sed -n 2,6p "$0"; exit 2; }
bag=$(realpath "$1")
png=$(realpath -m "$2")
shift 2
size=1366x768
after=25
while [ $# -gt 0 ]; do
  case "$1" in
    --size) size=$2; shift 2 ;;
    --after) after=$2; shift 2 ;;
    *) echo "rviz_screenshot.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -f "$bag" ] || { echo "rviz_screenshot.sh: no bag at $bag" >&2; exit 1; }
for tool in Xvfb import roscore roslaunch; do
  command -v "$tool" >/dev/null || { echo "rviz_screenshot.sh: $tool not found (bash scripts/setup.sh installs it)" >&2; exit 1; }
done

# shellcheck source=ros_env.sh
source "$root/scripts/ros_env.sh"

work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  if [ -n "${KEEP_WORK:-}" ]; then echo "rviz_screenshot.sh: logs kept in $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT

display=:$((90 + RANDOM % 100))
Xvfb "$display" -screen 0 "${size}x24" -nolisten tcp >"$work/xvfb.log" 2>&1 &
pids+=($!)
port=$((11800 + RANDOM % 100))
export ROS_MASTER_URI=http://localhost:$port ROS_HOME=$work/ros_home DISPLAY=$display
roscore -p "$port" >"$work/roscore.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do rosnode list >/dev/null 2>&1 && break; sleep 0.2; done
rosnode list >/dev/null 2>&1 || { echo "rviz_screenshot.sh: the ROS master did not start" >&2; exit 1; }

roslaunch adaptive_mvs demo.launch bag:="$bag" out:="$work/run" rviz:=true required:=false \
  >"$work/launch.log" 2>&1 &
pids+=($!)
start_delay=4  # demo.launch's default: the bag starts after it
sleep $((after + start_delay))
mkdir -p "$(dirname "$png")"
import -display "$display" -window root "$png.tmp.png"
mv "$png.tmp.png" "$png"
echo "rviz_screenshot.sh: $png ($size, ${after} s into the bag)"
