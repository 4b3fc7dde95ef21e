<!--
  Replay a bag through the terrain_nav graph on sim time:
    roslaunch terrain_nav replay.launch                       (the shipped sample bag, with rviz)
    roslaunch terrain_nav replay.launch bag:=/path/x.bag rviz:=false
  The test harness passes play:=false and runs rosbag play itself once its recorder is up.
-->
<launch>
  <arg name="bag" default="$(find terrain_nav)/data/generated/sample.bag" doc="bag to replay"/>
  <arg name="rate" default="1.0" doc="playback rate factor"/>
  <arg name="play" default="true" doc="start rosbag play from this launch file"/>
  <arg name="rviz" default="true" doc="open rviz with rviz/terrain_nav.rviz"/>
  <arg name="self_labels" default="false" doc="classifier trains online from stereo self-labels too"/>
  <arg name="camera" default="stereo"/>
  <arg name="model" default="" doc="terrain model for the classifier; empty: push one later"/>
  <arg name="cmd_vel" default="/terrain_motor/cmd_vel" doc="the motor's output: kept off /cmd_vel, the bag drives the robot"/>

  <param name="/use_sim_time" value="true"/>

  <include file="$(find terrain_nav)/launch/graph.launch">
    <arg name="camera" value="$(arg camera)"/>
    <arg name="self_labels" value="$(arg self_labels)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="cmd_vel" value="$(arg cmd_vel)"/>
  </include>

  <node if="$(arg play)" pkg="rosbag" type="play" name="rosbag_play" required="true" output="screen"
        args="--clock --delay=2 --rate=$(arg rate) $(arg bag)"/>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find terrain_nav)/rviz/terrain_nav.rviz"/>
</launch>
