<!-- Replays a bag (e.g. from `amvs make-bag`) into the mapping node under simulated time:
       roslaunch adaptive_mvs replay.launch bag:=/abs/path/room.bag rate:=0.5 rviz:=true
     Sets /use_sim_time and runs `rosbag play` with its clock option; record:=true records the
     node's outputs (and tf) to record_path; exit_at_end:=true ends the launch with the bag
     (the node saves the map and the weights on shutdown). Topics default to what amvs make-bag writes. -->
<launch>
  <arg name="bag" doc="bag to replay (absolute path)"/>
  <arg name="rate" default="1.0" doc="replay speed factor (lower it when keyframes are dropped)"/>
  <arg name="start_delay" default="5.0"
       doc="seconds before playback starts: the node loads its model first"/>
  <arg name="camera" default="/camera" doc="namespace of the image and camera_info topics"/>
  <arg name="image" default="image_raw" doc="image topic in that namespace"/>
  <arg name="world_frame" default="world"/>
  <arg name="camera_frame" default="" doc="empty = the images' frame_id (camera_optical)"/>
  <arg name="config" default="$(find adaptive_mvs)/config/default.yaml"/>
  <arg name="model" default="$(find adaptive_mvs)/models/adaptive_mvs_default.pt"/>
  <arg name="node_name" default="adaptive_mvs"/>
  <arg name="nodelet" default="false" doc="run the node as a nodelet in its own manager"/>
  <arg name="manager" default="adaptive_mvs_manager"/>
  <arg name="record" default="false" doc="record the outputs with rosbag record"/>
  <arg name="record_path" default="$(env HOME)/.ros/adaptive_mvs_replay.bag"
       doc="bag the outputs are recorded to (record:=true)"/>
  <arg name="rviz" default="false" doc="start rviz with config/adaptive_mvs.rviz"/>
  <arg name="output" default="screen"/>
  <arg name="exit_at_end" default="false"
       doc="end the launch when the bag has been played (the node then saves map and weights)"/>
  <arg name="map_path" default="~/.ros/adaptive_mvs_map.ply" doc="where the map is saved"/>
  <arg name="weights_path" default="~/.ros/adaptive_mvs_weights.pt"
       doc="where the adapted weights are saved"/>

  <param name="/use_sim_time" value="true"/>

  <include file="$(find adaptive_mvs)/launch/live.launch">
    <arg name="camera" value="$(arg camera)"/>
    <arg name="image" value="$(arg image)"/>
    <arg name="world_frame" value="$(arg world_frame)"/>
    <arg name="camera_frame" value="$(arg camera_frame)"/>
    <arg name="config" value="$(arg config)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="node_name" value="$(arg node_name)"/>
    <arg name="nodelet" value="$(arg nodelet)"/>
    <arg name="manager" value="$(arg manager)"/>
    <arg name="output" value="$(arg output)"/>
  </include>

  <param name="$(arg node_name)/map_path" value="$(arg map_path)"/>
  <param name="$(arg node_name)/weights_path" value="$(arg weights_path)"/>

  <node pkg="rosbag" type="play" name="adaptive_mvs_player" output="$(arg output)"
        required="$(arg exit_at_end)" args="--clock --delay=$(arg start_delay) --rate=$(arg rate) $(arg bag)"/>

  <node if="$(arg record)" pkg="rosbag" type="record" name="adaptive_mvs_recorder"
        output="$(arg output)"
        args="--output-name=$(arg record_path) /tf /tf_static /diagnostics
              /$(arg node_name)/depth /$(arg node_name)/depth/camera_info
              /$(arg node_name)/confidence /$(arg node_name)/cloud /$(arg node_name)/map
              /$(arg node_name)/adaptation"/>

  <include if="$(arg rviz)" file="$(find adaptive_mvs)/launch/rviz.launch"/>
</launch>
