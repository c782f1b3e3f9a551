#!/usr/bin/env bash
# The install space as a ROS user gets it (scripts/test.sh stage 2 runs this on its workspace):
#   scripts/test_install.sh WS BAG
# WS is a catkin workspace with this package in WS/src/adaptive_mvs, already built with
# catkin_make; BAG a short bag with depth (amvs make-bag --with-depth). It runs
# `catkin_make install`, checks that every installed program and library resolves its libraries
# without LD_LIBRARY_PATH (RUNPATH), that the scripts the launch files and docs name are
# installed, then hides the source tree (the workspace's link to it is moved away) and, with only
# the install space sourced, runs the installed `amvs adapt-bag` (which must read the installed config and
# weights) and `roslaunch adaptive_mvs demo.launch` to its end.
set -euo pipefail
ws=$(realpath "$1")
bag=$(realpath "$2")
inst=$ws/install
(cd "$ws" && catkin_make install -DPYTHON_EXECUTABLE=/usr/bin/python3 -DAMVS_BUILD_TESTS=OFF \
  >"$ws/install.log" 2>&1) || { tail -50 "$ws/install.log"; exit 1; }
test -f "$inst/setup.bash" || { echo "test_install: no setup.bash in $inst"; exit 1; }

echo "-- libraries resolve by RUNPATH (no LD_LIBRARY_PATH)"
for f in "$inst"/lib/adaptive_mvs/amvs "$inst"/lib/adaptive_mvs/mapping \
         "$inst"/lib/adaptive_mvs/dataset_player "$inst"/lib/libadaptive_mvs_*.so; do
  test -e "$f" || { echo "test_install: $f is not installed"; exit 1; }
  libs=$(env -u LD_LIBRARY_PATH ldd "$f")
  if grep -q "not found" <<<"$libs"; then
    echo "test_install: $f does not find its libraries:"
    grep "not found" <<<"$libs"
    exit 1
  fi
done
echo "-- scripts installed"
for s in demo_recorder.py import_mvsnet_pytorch.py plot_training.py plot_prequential.py \
         adaptation_table.py pfm_io.py; do
  test -f "$inst/lib/adaptive_mvs/$s" || { echo "test_install: $s is not installed"; exit 1; }
done
for f in config/default.yaml models/adaptive_mvs_default.pt launch/demo.launch package.xml; do
  test -f "$inst/share/adaptive_mvs/$f" || { echo "test_install: share/$f missing"; exit 1; }
done

# The source tree out of reach while the install runs.
link=$ws/src/adaptive_mvs
hidden=$ws/src_hidden_adaptive_mvs
mv "$link" "$hidden"
trap 'mv "$hidden" "$link"' EXIT
out=$(mktemp -d /tmp/adaptive_mvs_install_run.XXXXXX)
port=$((20000 + RANDOM % 20000))
env -i HOME="$HOME" PATH=/usr/bin:/bin TMPDIR="${TMPDIR:-/tmp}" bash -c '
  set -eo pipefail
  source "$0/setup.bash"
  inst=$0 bag=$1 out=$2 port=$3
  echo "-- amvs from the install reads the installed config and weights"
  "$inst/lib/adaptive_mvs/amvs" adapt-bag "$bag" -o "$out/adapt" --no-adapt --limit 6 --no-images \
    --threads 1 >"$out/adapt.log" 2>&1 || { cat "$out/adapt.log"; exit 1; }
  grep -q "config: $inst/share/adaptive_mvs/config/default.yaml" "$out/adapt.log" ||
    { echo "test_install: adapt-bag did not read the installed config:"; cat "$out/adapt.log"; exit 1; }
  grep -q "checkpoint $inst/share/adaptive_mvs/models/adaptive_mvs_default.pt" "$out/adapt.log" ||
    { echo "test_install: adapt-bag did not load the installed weights:"; cat "$out/adapt.log"; exit 1; }
  echo "-- roslaunch adaptive_mvs demo.launch from the install"
  export ROS_MASTER_URI=http://localhost:$port ROS_HOME=$out/ros_home
  timeout 600 roslaunch -p "$port" adaptive_mvs demo.launch bag:="$bag" out:="$out/demo" \
    quiet_seconds:=4 >"$out/demo.log" 2>&1 || { tail -40 "$out/demo.log"; exit 1; }
  for f in metrics.json keyframes.csv map.ply; do
    test -s "$out/demo/$f" || { echo "test_install: demo.launch left no $f"; tail -40 "$out/demo.log"; exit 1; }
  done
' "$inst" "$bag" "$out" "$port"
rm -rf "$out"
echo "test_install: the install space runs without the source tree"
