<!--
  The terrain_nav processing graph, shared by robot.launch (live camera) and replay.launch (bag).
  In:  <camera>/left|right/image_raw + camera_info (rectified or raw; stereo_image_proc rectifies)
  Out: <camera>/points2, <camera>/disparity, <camera>/left/image_rect_color,
       /stereo_ground/labelled_cloud, /stereo_ground/ground_plane,
       /terrain_classifier/labels | overlay | confidence | novelty, /diagnostics
  Model push: rosrun terrain_nav push_model MODEL.json  (or publish it on /terrain_classifier/model)
-->
<launch>
  <arg name="camera" default="stereo" doc="namespace of the stereo camera's topics"/>
  <arg name="max_depth_m" default="15.0" doc="stereo points farther than this are ignored [m]"/>
  <arg name="camera_pitch_deg" default="20.0" doc="the camera's downward pitch on the robot [deg]"/>
  <arg name="obstacle_height_m" default="0.04" doc="stereo-only obstacle height: the robot's clearance [m]"/>
  <arg name="model" default="" doc="terrain model to start the classifier with; empty: wait for a push"/>

  <group ns="$(arg camera)">
    <!-- Debian's stereo_image_proc, unchanged: debayer, rectify, block matching, point cloud. -->
    <node pkg="stereo_image_proc" type="stereo_image_proc" name="stereo_image_proc" output="log">
      <param name="queue_size" value="10"/>
      <param name="approximate_sync" value="false"/>
    </node>
  </group>

  <node pkg="terrain_nav" type="stereo_monitor" name="stereo_monitor" output="screen">
    <remap from="points2" to="$(arg camera)/points2"/>
    <param name="max_depth_m" value="$(arg max_depth_m)"/>
  </node>

  <node pkg="terrain_nav" type="stereo_ground" name="stereo_ground" output="screen">
    <remap from="points2" to="$(arg camera)/points2"/>
    <param name="camera_pitch_deg" value="$(arg camera_pitch_deg)"/>
    <param name="obstacle_height_m" value="$(arg obstacle_height_m)"/>
    <param name="max_range_m" value="$(arg max_depth_m)"/>
  </node>

  <node pkg="terrain_nav" type="terrain_classifier" name="terrain_classifier" output="screen">
    <remap from="image" to="$(arg camera)/left/image_rect_color"/>
    <param name="model_path" value="$(arg model)"/>
  </node>
</launch>
