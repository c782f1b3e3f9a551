<library path="lib/libadaptive_mvs_nodelet">
  <class name="adaptive_mvs/MappingNodelet" type="adaptive_mvs_ros::MappingNodelet"
         base_class_type="nodelet::Nodelet">
    <description>
      Dense depth, confidence and a fused map from a moving camera with an online-adapting
      MVS network (the mapping_node as a nodelet). See docs/ROS_API.md.
    </description>
  </class>
</library>
