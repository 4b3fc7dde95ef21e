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
  <arg name="max_depth_m" default="15.0" doc="stereo points farther than this are ignored [m]"/>
  <arg name="camera_pitch_deg" default="20.0" doc="only where /tf has no mount (base_frame -> the camera's optical frame): the camera's downward pitch [deg]"/>
  <arg name="base_frame" default="base_link" doc="the robot frame the camera's mount is read from in /tf, its x-y plane parallel to the ground"/>
  <arg name="base_height_m" default="0.0" doc="height of base_frame's origin above the ground (0: base_footprint, or a base_link on the ground) [m]"/>
  <arg name="stereo_algorithm" default="sgbm" doc="terrain_stereo's matcher: sgbm (semi-global on the half-size pair: dense on asphalt and dirt) or bm (block matching, as stereo_image_proc)"/>
  <arg name="obstacle_height_m" default="0.04" doc="stereo-only obstacle height: the robot's clearance [m]"/>
  <arg name="override_height_m" default="0.15" doc="stereo above this is lethal whatever the classifier says (paper 5.2) [m]"/>
  <arg name="robot_half_width_m" default="0.15" doc="obstacles are inflated by this (paper 5.2.1) [m]"/>
  <arg name="map_size_m" default="15.0" doc="side of the rolling cost map [m]"/>
  <arg name="map_resolution_m" default="0.05" doc="cost map cell size [m/cell]"/>
  <arg name="costmap_layers" default="fusion,inflation" doc="the cost map's layers in order, by name (the registry's layers: docs/nodes.md, terrain_costmap ~layers)"/>
  <arg name="gps_datum" default="" doc="LAT,LON[,YAW_DEG] of odom's origin, for GPS goals; empty: none"/>
  <arg name="max_speed_mps" default="0.5" doc="motor speed limit [m/s]"/>
  <arg name="max_turn_rate_radps" default="1.0" doc="motor turn-rate limit [rad/s]"/>
  <arg name="goal_tolerance_m" default="0.3" doc="the motor stops, and a move_base action goal succeeds, this close to the goal [m]"/>
  <arg name="classifier_threads" default="1" doc="separate nodes: the classifier's worker threads (0: every core); 1 leaves a core to stereo on a 2-core computer"/>
  <arg name="process_classifier_threads" default="0" doc="one_process: the classifier's worker threads (0: every core; its stages take turns on the cores as frames come, so the classifier may use both while stereo waits)"/>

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
    <arg name="max_depth_m" value="$(arg max_depth_m)"/>
    <arg name="camera_pitch_deg" value="$(arg camera_pitch_deg)"/>
    <arg name="base_frame" value="$(arg base_frame)"/>
    <arg name="base_height_m" value="$(arg base_height_m)"/>
    <arg name="stereo_algorithm" value="$(arg stereo_algorithm)"/>
    <arg name="obstacle_height_m" value="$(arg obstacle_height_m)"/>
    <arg name="override_height_m" value="$(arg override_height_m)"/>
    <arg name="robot_half_width_m" value="$(arg robot_half_width_m)"/>
    <arg name="map_size_m" value="$(arg map_size_m)"/>
    <arg name="map_resolution_m" value="$(arg map_resolution_m)"/>
    <arg name="costmap_layers" value="$(arg costmap_layers)"/>
    <arg name="gps_datum" value="$(arg gps_datum)"/>
    <arg name="max_speed_mps" value="$(arg max_speed_mps)"/>
    <arg name="max_turn_rate_radps" value="$(arg max_turn_rate_radps)"/>
    <arg name="goal_tolerance_m" value="$(arg goal_tolerance_m)"/>
    <arg name="classifier_threads" value="$(arg classifier_threads)"/>
    <arg name="process_classifier_threads" value="$(arg process_classifier_threads)"/>
  </include>

  <node if="$(arg play)" pkg="rosbag" type="play" name="rosbag_play" required="true" output="screen"
        args="--clock --delay=2 --rate=$(arg rate) $(arg bag)"/>

  <node if="$(arg goal)" pkg="rostopic" type="rostopic" name="goal" output="log"
        args="pub -l /move_base_simple/goal geometry_msgs/PoseStamped '{header: {frame_id: odom}, pose: {position: {x: $(arg goal_x), y: $(arg goal_y)}, orientation: {w: 1.0}}}'"/>

  <!-- Respawned: under Xvfb with Mesa llvmpipe, rviz 1.14 now and then aborts while it starts. -->
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" output="screen" respawn="true" respawn_delay="2" args="-d $(find terrain_nav)/rviz/terrain_nav.rviz"/>
</launch>
