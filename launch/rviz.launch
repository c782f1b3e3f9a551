<!-- rviz with the mapping node's outputs: depth and confidence images, the keyframe cloud, the
     fused map and tf, fixed frame world.
       roslaunch adaptive_mvs rviz.launch -->
<launch>
  <arg name="config" default="$(find adaptive_mvs)/config/adaptive_mvs.rviz"
       doc="rviz configuration (its topics assume node_name adaptive_mvs)"/>
  <node pkg="rviz" type="rviz" name="adaptive_mvs_rviz" args="-d $(arg config)"/>
</launch>
