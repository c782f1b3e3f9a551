#!/usr/bin/env bash
# Builds adaptive_mvs the three supported ways and runs every test:
#   1. core only (BUILD_ROS=OFF: no ROS, no catkin), with its tests;
#   2. inside a catkin workspace with catkin_make (the package symlinked into ws/src);
#   3. standalone CMake with the ROS adapter (build/), with all tests -- the final report.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
jobs=$(nproc)
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1

echo "== 1/3 core-only build (BUILD_ROS=OFF) =="
BUILD_ROS=OFF BUILD_DIR="$root/build-core" bash scripts/build.sh
(cd build-core && ctest --output-on-failure -j"$jobs")

echo "== 2/3 catkin workspace build (catkin_make) =="
ws="$root/ws"
mkdir -p "$ws/src"
ln -sfn "$root" "$ws/src/adaptive_mvs"
(cd "$ws" && catkin_make -DPYTHON_EXECUTABLE=/usr/bin/python3 -DAMVS_BUILD_TESTS=OFF \
  -j"$jobs" >"$ws/catkin_make.log" 2>&1) || { tail -50 "$ws/catkin_make.log"; exit 1; }
"$ws/devel/lib/adaptive_mvs/amvs" --version
test -f "$ws/devel/include/adaptive_mvs/AdaptationStatus.h"
test -f "$ws/devel/lib/libadaptive_mvs_ros.so"
echo "catkin_make: package built, amvs runs, messages generated"

echo "== 3/3 standalone build with ROS, all tests =="
bash scripts/build.sh
cd build
ctest --output-on-failure -j"$jobs"
