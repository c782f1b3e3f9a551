<!-- The demo: replays a bag with ground-truth depth (amvs make-bag with its depth option) into
     the mapping node under simulated time, records what the node publishes, and ends by itself
     once the bag is played and the node has nothing left to infer. scripts/demo.sh runs it
     twice (adaptation on and off) on a rendered sequence of a domain the default weights have
     not seen:
       roslaunch adaptive_mvs demo.launch bag:=/abs/room.bag out:=/abs/output/demo/adapt_on
       roslaunch adaptive_mvs demo.launch bag:=... out:=... adaptation:=false rviz:=true
     The recorder (scripts/demo_recorder.py) writes into out: keyframes.csv, adaptation.csv,
     adaptation.png, strip.png, metrics.json, and the node's map.ply and weights.pt. -->
<launch>
  <arg name="bag" doc="bag with /camera/image_raw, camera_info, tf and /camera/depth/image (absolute path)"/>
  <arg name="out" doc="output folder of this run (absolute path)"/>
  <arg name="adaptation" default="true" doc="online self-supervised adaptation on or off"/>
  <arg name="label" default="adaptation $(arg adaptation)" doc="name of the run in plots"/>
  <arg name="rate" default="1.0" doc="replay speed factor"/>
  <arg name="start_delay" default="4.0" doc="seconds before playback: the node loads its model"/>
  <arg name="config" default="$(find adaptive_mvs)/config/default.yaml"/>
  <arg name="demo_config" default="$(find adaptive_mvs)/config/demo.yaml"
       doc="overrides of config for the demo (network input size, threads)"/>
  <arg name="model" default="$(find adaptive_mvs)/models/adaptive_mvs_default.pt"/>
  <arg name="quiet_seconds" default="8.0"
       doc="after the bag: wall seconds without new output before the run is recorded"/>
  <arg name="rviz" default="false" doc="start rviz on the same run"/>
  <arg name="output" default="log" doc="screen | log (the node's output)"/>
  <arg name="required" default="true"
       doc="the launch ends when the recorder has written the results (rostest: false)"/>

  <param name="/use_sim_time" value="true"/>

  <include file="$(find adaptive_mvs)/launch/live.launch">
    <arg name="camera" value="/camera"/>
    <arg name="image" value="image_raw"/>
    <arg name="config" value="$(arg config)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="output" value="$(arg output)"/>
  </include>
  <rosparam command="load" file="$(arg demo_config)" ns="adaptive_mvs"/>
  <group ns="adaptive_mvs">
    <param name="model_path" value="$(arg model)"/>
    <param name="adaptation_enabled" value="$(arg adaptation)"/>
    <param name="map_path" value="$(arg out)/map.ply"/>
    <param name="weights_path" value="$(arg out)/weights.pt"/>
  </group>

  <node pkg="rosbag" type="play" name="adaptive_mvs_player" output="log"
        args="--clock --quiet --delay=$(arg start_delay) --rate=$(arg rate) $(arg bag)"/>

  <node pkg="adaptive_mvs" type="demo_recorder.py" name="demo_recorder" output="screen"
        required="$(arg required)">
    <param name="bag" value="$(arg bag)"/>
    <param name="out" value="$(arg out)"/>
    <param name="label" value="$(arg label)"/>
    <param name="quiet_seconds" value="$(arg quiet_seconds)"/>
  </node>

  <include if="$(arg rviz)" file="$(find adaptive_mvs)/launch/rviz.launch"/>
</launch>
