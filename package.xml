<?xml version="1.0"?>
<package format="3">
  <name>adaptive_mvs</name>
  <version>0.1.0</version>
  <description>
    Dense 3D mapping from a single moving camera with a learned multi-view-stereo network
    (MVSNet plus a learned confidence mask) that keeps adapting itself online by
    self-supervision. Publishes depth, confidence and fused PointCloud2 maps.
  </description>
  <maintainer email="maintainers@adaptive-mvs.org">adaptive_mvs maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend>cmake</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>roscpp</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>cv_bridge</depend>
  <depend>image_transport</depend>
  <depend>tf2</depend>
  <depend>tf2_msgs</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_geometry_msgs</depend>
  <depend>rosbag</depend>
  <depend>nodelet</depend>
  <depend>pluginlib</depend>
  <depend>eigen</depend>
  <depend>libopencv-dev</depend>
  <depend>libtorch-dev</depend>
  <build_depend>libgloo-dev</build_depend>
  <depend>libcli11-dev</depend>
  <depend>nlohmann-json3-dev</depend>
  <depend>libpcl-all-dev</depend>
  <depend>yaml-cpp</depend>
  <depend>boost</depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <test_depend>gtest</test_depend>
  <test_depend>rostest</test_depend>
  <test_depend>rospy</test_depend>
  <test_depend>rosnode</test_depend>
  <test_depend>roslib</test_depend>
  <exec_depend>rviz</exec_depend>

  <export>
    <nodelet plugin="${prefix}/nodelet_plugins.xml"/>
  </export>
</package>
