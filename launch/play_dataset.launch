<!-- Play a dataset folder as a posed camera stream:
       roslaunch adaptive_mvs play_dataset.launch dataset:=/path/to/sequence rate:=10
     Publishes /dataset_player/image (+camera_info), /dataset_player/depth (+camera_info), tf. -->
<launch>
  <arg name="dataset" doc="dataset folder (RGB-D sequence, MVSNet scan, amvs render output)"/>
  <arg name="format" default="auto"/>
  <arg name="rate" default="5.0"/>
  <arg name="loop" default="false"/>
  <arg name="color_intrinsics" default="[]" doc="RGB-D colour fx fy cx cy, e.g. [525,525,320,240]"/>
  <node pkg="adaptive_mvs" type="dataset_player" name="dataset_player" output="screen"
        required="true">
    <rosparam command="load" file="$(find adaptive_mvs)/config/dataset_player.yaml"/>
    <param name="dataset" value="$(arg dataset)"/>
    <param name="format" value="$(arg format)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="loop" value="$(arg loop)"/>
    <rosparam param="color_intrinsics" subst_value="true">$(arg color_intrinsics)</rosparam>
  </node>
</launch>
