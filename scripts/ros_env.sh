# Sourced by the scripts that start ROS processes (demo.sh, rviz_screenshot.sh) with $root set
# to the checkout: ROS's Python tools (roslaunch, rospy, the demo recorder) need Debian's
# python3, and the package is found in the build's devel space and in the checkout.
export PATH=/usr/bin:$PATH
set +u
# shellcheck disable=SC1091
source /opt/ros/*/setup.bash 2>/dev/null || true
# shellcheck disable=SC1091
source "$root/build/devel/setup.bash"
set -u
export ROS_PACKAGE_PATH="$root${ROS_PACKAGE_PATH:+:$ROS_PACKAGE_PATH}"
