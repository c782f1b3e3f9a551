#!/usr/bin/env bash
# Installs everything adaptive_mvs needs from Debian 12's own archive (non-interactive,
# idempotent). Run as root or as a user with sudo. Nothing is downloaded from anywhere else.
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake ccache git pkg-config
  # core: LibTorch (CPU build), OpenCV, Eigen, CLI11, YAML, JSON, PCL
  libtorch-dev python3-torch libopencv-dev libeigen3-dev libcli11-dev libyaml-cpp-dev
  nlohmann-json3-dev libpcl-dev
  # Gloo's headers, which LibTorch's c10d headers include (multi-process training)
  libgloo-dev
  # an optimised BLAS behind libblas.so.3 (Debian's default is the slow reference one;
  # the OpenMP build shares LibTorch's thread pool): docs/PERFORMANCE.md
  libopenblas0-openmp
  # ROS 1 (Debian's packaging) for the node and the catkin build
  catkin python3-catkin-pkg ros-core-dev ros-message-generation libroscpp-dev
  libsensor-msgs-dev libstd-msgs-dev libgeometry-msgs-dev libcv-bridge-dev
  libimage-transport-dev libtf2-ros-dev libtf2-msgs-dev libpcl-conversions-dev librosbag-dev python3-rosbag
  python3-rostest librostest-dev python3-rospy libstd-srvs-dev python3-std-srvs libnav-msgs-dev
  libdiagnostic-msgs-dev python3-diagnostic-msgs libtf2-geometry-msgs-dev libnodeletlib-dev
  libnodelet-dev libnodeletlib-tools python3-nodelet pluginlib-dev python3-sensor-msgs
  python3-geometry-msgs python3-nav-msgs python3-tf2-msgs python3-rostopic python3-roslaunch
  python3-rosnode python3-rosservice python3-rosgraph-msgs rosbash
  # rviz (headless under xvfb for screenshots with imagemagick)
  rviz xvfb imagemagick
  # tests and tools (clang-format: the format test, scripts/check_format.sh)
  libgtest-dev libbenchmark-dev python3-matplotlib python3-numpy python3-pil clang-format
  # fuzzing and sanitizers (scripts/fuzz.sh): clang with its libFuzzer and sanitizer runtimes
  clang libclang-rt-14-dev
  # photographs the renderer paints on surfaces of the training corpus (read where they are
  # installed, never copied; licences in docs/DATASETS.md): KDE's (GPL-2+), MATE's (GPL-2+ and
  # CC-BY-SA), UKUI's (CC-BY-SA-3.0) and GNOME's (CC-BY-SA) wallpapers
  plasma-workspace-wallpapers mate-backgrounds ukui-wallpapers gnome-backgrounds
)

if [ "$(id -u)" -eq 0 ]; then
  as_root=()
elif command -v sudo >/dev/null 2>&1; then
  as_root=(sudo)
else
  echo "setup.sh: needs root to install packages; run it as root or install sudo" >&2
  exit 1
fi

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null || true)
  [ "$status" = "installed" ] || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup.sh: all ${#packages[@]} packages already installed"
  exit 0
fi

echo "setup.sh: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -q
"${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
  -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold "${missing[@]}"
echo "setup.sh: done"
