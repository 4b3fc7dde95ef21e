<!--
  On the robot: the stereo camera driver publishes <camera>/left|right/image_raw + camera_info;
  this starts the terrain_nav graph on them.   roslaunch terrain_nav robot.launch camera:=stereo
-->
<launch>
  <arg name="camera" default="stereo" doc="namespace of the stereo camera's topics"/>
  <param name="/use_sim_time" value="false"/>
  <include file="$(find terrain_nav)/launch/graph.launch">
    <arg name="camera" value="$(arg camera)"/>
  </include>
</launch>
