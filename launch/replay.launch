<!--
  Replay a bag through the terrain_nav graph on sim time:
    roslaunch terrain_nav replay.launch                       (the shipped sample bag, with rviz: its
                                                               taught model and a goal at the drive's end)
    roslaunch terrain_nav replay.launch bag:=/path/x.bag model:=/path/m.json goal:=false rviz:=false
  The test harness passes play:=false model:=none goal:=false and pushes models and goals itself
  (roslaunch ignores an empty model:= on its command line: "none" is how to start without one).
-->
<launch>
  <arg name="bag" default="$(find terrain_nav)/data/generated/sample.bag" doc="bag to replay"/>
  <arg name="rate" default="1.0" doc="playback rate factor"/>
  <arg name="play" default="true" doc="start rosbag play from this launch file"/>
  <arg name="rviz" default="true" doc="open rviz with rviz/terrain_nav.rviz"/>
  <arg name="self_labels" default="false" doc="classifier trains online from stereo self-labels too"/>
  <arg name="classifier_device" default="auto" doc="cpu, gpu or auto (a hardware GPU if there is one, else the CPU)"/>
  <arg name="backbone" default="efficientnet-lite0" doc="the classifier's features (efficientnet-lite0/2 for a CPU that cannot keep up at full resolution); the model must be trained on the same"/>
  <arg name="camera" default="stereo"/>
  <arg name="one_process" default="true" doc="the whole graph in one process (terrain_perception), as robot.launch runs it; false: separate nodes"/>
  <arg name="stereo_in_process" default="false" doc="separate nodes: terrain_stereo in place of stereo_image_proc"/>
  <arg name="model" default="$(find terrain_nav)/data/generated/sample_model.json" doc="terrain model for the classifier (default: the sample's, made by setup); none: push one later"/>
  <arg name="goal" default="true" doc="send goal_x, goal_y (odom) as a 2D Nav Goal once the planner is up"/>
  <arg name="goal_x" default="10.49" doc="goal in odom [m]; the default is the sample drive's (terrain_replay::sample::sample_goal)"/>
  <arg name="goal_y" default="-0.67"/>
  <arg name="cmd_vel" default="/terrain_motor/cmd_vel" doc="the motor's output: kept off /cmd_vel, the bag drives the robot"/>

  <param name="/use_sim_time" value="true"/>

  <include file="$(find terrain_nav)/launch/graph.launch">
    <arg name="camera" value="$(arg camera)"/>
    <arg name="one_process" value="$(arg one_process)"/>
    <arg name="stereo_in_process" value="$(arg stereo_in_process)"/>
    <arg name="self_labels" value="$(arg self_labels)"/>
    <arg name="classifier_device" value="$(arg classifier_device)"/>
    <arg name="backbone" value="$(arg backbone)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="cmd_vel" value="$(arg cmd_vel)"/>
  </include>

  <node if="$(arg play)" pkg="rosbag" type="play" name="rosbag_play" required="true" output="screen"
        args="--clock --delay=2 --rate=$(arg rate) $(arg bag)"/>

  <node if="$(arg goal)" pkg="rostopic" type="rostopic" name="goal" output="log"
        args="pub -l /move_base_simple/goal geometry_msgs/PoseStamped '{header: {frame_id: odom}, pose: {position: {x: $(arg goal_x), y: $(arg goal_y)}, orientation: {w: 1.0}}}'"/>

  <!-- Respawned: under Xvfb with Mesa llvmpipe, rviz 1.14 now and then aborts while it starts. -->
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" output="screen" respawn="true" respawn_delay="2" args="-d $(find terrain_nav)/rviz/terrain_nav.rviz"/>
</launch>
