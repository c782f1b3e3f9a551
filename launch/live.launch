<!-- The mapping node on a live (or replayed) posed camera:
       roslaunch adaptive_mvs live.launch camera:=/camera image:=image_rect_color
     Images must be rectified (rgb8/bgr8/rgba8/bgra8/mono8) with their camera_info beside them;
     the pose comes from tf (world_frame -> camera frame at the image stamp) unless the config
     says pose_source: pose|odometry. Outputs on /<node_name>/...: docs/ROS_API.md. -->
<launch>
  <arg name="camera" default="/camera" doc="namespace of the camera driver"/>
  <arg name="image" default="image_rect_color"
       doc="rectified image topic in that namespace (camera_info is read beside it)"/>
  <arg name="world_frame" default="world" doc="fixed frame of the poses and of the map"/>
  <arg name="camera_frame" default="" doc="camera optical frame; empty = the images' frame_id"/>
  <arg name="config" default="$(find adaptive_mvs)/config/default.yaml"
       doc="parameter file (all parameters with their defaults: config/default.yaml)"/>
  <arg name="model" default="$(find adaptive_mvs)/models/adaptive_mvs_default.pt"
       doc="network checkpoint to start from"/>
  <arg name="pose_topic" default="pose"
       doc="PoseStamped / Odometry topic when the config sets pose_source pose|odometry"/>
  <arg name="map_path" default="~/.ros/adaptive_mvs_map.ply"
       doc="where ~save_map and shutdown write the map (PLY)"/>
  <arg name="weights_path" default="~/.ros/adaptive_mvs_weights.pt"
       doc="where ~save_weights and shutdown write the adapted weights"/>
  <arg name="node_name" default="adaptive_mvs" doc="node name: outputs on /node_name/..."/>
  <arg name="nodelet" default="false" doc="true: load adaptive_mvs/MappingNodelet into a manager"/>
  <arg name="manager" default="adaptive_mvs_manager" doc="nodelet manager (nodelet:=true)"/>
  <arg name="start_manager" default="true"
       doc="nodelet:=true: start the manager here (false: join the camera driver's)"/>
  <arg name="output" default="screen" doc="screen | log"/>

  <!-- OpenMP threads that sleep while they wait instead of spinning: beside other processes
       (drivers, SLAM, another network) the network then slows in proportion to the cores
       taken, not 3x (docs/PERFORMANCE.md, "Under load"). Set OMP_WAIT_POLICY in the
       environment to override; a manager started elsewhere (start_manager:=false) keeps its
       own environment. -->
  <env name="OMP_WAIT_POLICY" value="$(optenv OMP_WAIT_POLICY PASSIVE)"/>

  <!-- Parameters in the node's private namespace, shared by node and nodelet. -->
  <rosparam command="load" file="$(arg config)" ns="$(arg node_name)"/>
  <param name="$(arg node_name)/model_path" value="$(arg model)"/>
  <param name="$(arg node_name)/world_frame" value="$(arg world_frame)"/>
  <param name="$(arg node_name)/camera_frame" value="$(arg camera_frame)" type="str"/>
  <param name="$(arg node_name)/map_path" value="$(arg map_path)"/>
  <param name="$(arg node_name)/weights_path" value="$(arg weights_path)"/>

  <node unless="$(arg nodelet)" pkg="adaptive_mvs" type="mapping" name="$(arg node_name)"
        output="$(arg output)" required="true">
    <remap from="image" to="$(arg camera)/$(arg image)"/>
    <remap from="pose" to="$(arg pose_topic)"/>
  </node>

  <group if="$(arg nodelet)">
    <node if="$(arg start_manager)" pkg="nodelet" type="nodelet" name="$(arg manager)"
          args="manager" output="$(arg output)" required="true"/>
    <node pkg="nodelet" type="nodelet" name="$(arg node_name)"
          args="load adaptive_mvs/MappingNodelet $(arg manager)" output="$(arg output)"
          required="true">
      <remap from="image" to="$(arg camera)/$(arg image)"/>
      <remap from="pose" to="$(arg pose_topic)"/>
    </node>
  </group>
</launch>
