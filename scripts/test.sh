#!/usr/bin/env bash
# Builds adaptive_mvs the three supported ways and runs every test:
#   1. core only (BUILD_ROS=OFF: no ROS, no catkin), with its tests;
#   2. inside a catkin workspace with catkin_make (the package symlinked into <ws>/src), and the
#      node tests with rostest (a real master) against that workspace; then its install space
#      (catkin_make install) run on its own (scripts/test_install.sh);
#   3. standalone CMake with the ROS adapter (build/), with all tests;
#   4. the libFuzzer harnesses of every parser (clang, ASan + UBSan: build-fuzz/), replaying
#      their seed corpora and the crash files of fixed findings (scripts/fuzz.sh --replay).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
jobs=$(nproc)
# ccache (when installed) serves recompiles of unchanged files, also through the precompiled
# LibTorch headers.
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1
export CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime

echo "== 1/4 core-only build (BUILD_ROS=OFF) =="
BUILD_ROS=OFF BUILD_DIR="$root/build-core" bash scripts/build.sh
(cd build-core && ctest --output-on-failure -j"$jobs")

echo "== 2/4 catkin workspace build (catkin_make) and rostest =="
# The workspace lives outside the repository: a symlink to the package inside its own tree
# would make ROS's file lookups recurse. AMVS_CATKIN_WS keeps it somewhere for inspection.
if [ -n "${AMVS_CATKIN_WS:-}" ]; then
  ws=$AMVS_CATKIN_WS
else
  ws=$(mktemp -d /tmp/adaptive_mvs_ws.XXXXXX)
  trap 'rm -rf "$ws"' EXIT
fi
mkdir -p "$ws/src"
ln -sfn "$root" "$ws/src/adaptive_mvs"
(cd "$ws" && catkin_make -DPYTHON_EXECUTABLE=/usr/bin/python3 -DAMVS_BUILD_TESTS=OFF \
  -j"$jobs" >"$ws/catkin_make.log" 2>&1) || { tail -50 "$ws/catkin_make.log"; exit 1; }
"$ws/devel/lib/adaptive_mvs/amvs" --version
test -f "$ws/devel/include/adaptive_mvs/AdaptationStatus.h"
test -f "$ws/devel/lib/libadaptive_mvs_ros.so"
echo "catkin_make: package built, amvs runs, messages generated"
rm -rf "$ws/test_data" "$ws/test_data.bag"
# 24 views: enough keyframes for the mapping node's windows and adaptation steps.
"$ws/devel/lib/adaptive_mvs/amvs" render --domain indoor-room --format rgbd --views 24 \
  --width 160 --height 128 --out "$ws/test_data" >"$ws/test_data.log" 2>&1 || {
  cat "$ws/test_data.log"; exit 1; }
# The same sequence as a bag (image, camera_info, tf, ground-truth depth) for the node's test.
"$ws/devel/lib/adaptive_mvs/amvs" make-bag "$ws/test_data/indoor-room_0" -o "$ws/test_data.bag" \
  --with-depth >>"$ws/test_data.log" 2>&1 || { cat "$ws/test_data.log"; exit 1; }
(
  set +u
  # ROS's Python nodes (rostest's hztest) start with `env python3`: use Debian's, which has rospy.
  export PATH="/usr/bin:$PATH"
  # shellcheck disable=SC1091
  source "$ws/devel/setup.bash"
  # Every test gets both inputs (roslaunch ignores arguments a file does not declare).
  for t in "$root"/test/ros/*.test; do
    rostest "$t" dataset:="$ws/test_data/indoor-room_0" bag:="$ws/test_data.bag"
  done
)
# The install space: catkin_make install, then the demo's launch file from it alone.
bash scripts/test_install.sh "$ws" "$ws/test_data.bag"

echo "== 3/4 standalone build with ROS, all tests =="
bash scripts/build.sh
(cd build && ctest --output-on-failure -j"$jobs")

echo "== 4/4 fuzzing harnesses: seed corpora and fixed crashes replayed (ASan + UBSan) =="
AMVS="$root/build/amvs" bash scripts/fuzz.sh --replay
