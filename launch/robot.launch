<!--
  On the robot: the stereo camera driver publishes <camera>/left|right/image_raw + camera_info;
  this starts the terrain_nav graph on them.   roslaunch terrain_nav robot.launch camera:=stereo
-->
<launch>
  <arg name="self_labels" default="false" doc="classifier trains online from stereo self-labels too"/>
  <arg name="camera" default="stereo" doc="namespace of the stereo camera's topics"/>
  <arg name="model" default="" doc="terrain model to start with; empty: wait for one pushed from teach.launch"/>
  <arg name="camera_pitch_deg" default="20.0" doc="the camera's downward pitch on the robot [deg]"/>
  <arg name="gps_datum" default="" doc="LAT,LON[,YAW_DEG] of odom's origin, for GPS goals"/>
  <arg name="cmd_vel" default="/cmd_vel" doc="the base's Twist input"/>
  <arg name="classifier_device" default="auto" doc="cpu, gpu or auto (a hardware GPU, e.g. a Jetson's, if there is one)"/>
  <arg name="backbone" default="efficientnet-lite0" doc="the classifier's features (efficientnet-lite0/2 for a CPU that cannot keep up at full resolution); the model must be trained on the same"/>
  <param name="/use_sim_time" value="false"/>
  <include file="$(find terrain_nav)/launch/graph.launch">
    <arg name="camera" value="$(arg camera)"/>
    <arg name="self_labels" value="$(arg self_labels)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="camera_pitch_deg" value="$(arg camera_pitch_deg)"/>
    <arg name="gps_datum" value="$(arg gps_datum)"/>
    <arg name="cmd_vel" value="$(arg cmd_vel)"/>
    <arg name="classifier_device" value="$(arg classifier_device)"/>
    <arg name="backbone" value="$(arg backbone)"/>
  </include>
</launch>
