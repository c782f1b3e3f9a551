#!/usr/bin/env bash
# Builds adaptive_mvs (core, ROS adapter, amvs, tests) into build/ with the system's packages.
#   BUILD_DIR=...      build folder (default: build)
#   BUILD_ROS=OFF      core, tools and core tests only (no ROS, no catkin)
#   Torch_DIR=...      another LibTorch, e.g. a CUDA one (.../share/cmake/Torch)
#   AMVS_DISTRIBUTED=  ON (default: multi-process training, needs Gloo's headers), AUTO, OFF
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build_dir=${BUILD_DIR:-$root/build}
# ccache (when installed) serves recompiles of unchanged files, also through the precompiled
# LibTorch headers, whichever folder the checkout is in.
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$root} CCACHE_NOHASHDIR=${CCACHE_NOHASHDIR:-1}
export CCACHE_SLOPPINESS=${CCACHE_SLOPPINESS:-pch_defines,time_macros,include_file_mtime,include_file_ctime}
args=(-S "$root" -B "$build_dir" -DPYTHON_EXECUTABLE=/usr/bin/python3 -DBUILD_ROS="${BUILD_ROS:-ON}"
      -DAMVS_DISTRIBUTED="${AMVS_DISTRIBUTED:-ON}")
[ -n "${Torch_DIR:-}" ] && args+=(-DTorch_DIR="$Torch_DIR")
mkdir -p "$build_dir"
cmake "${args[@]}" ${CMAKE_ARGS:-} >"$build_dir/configure.log" 2>&1 || {
  cat "$build_dir/configure.log"; exit 1; }
cmake --build "$build_dir" -j"$(nproc)"
echo "build.sh: built into $build_dir"
