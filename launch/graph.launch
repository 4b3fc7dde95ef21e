<!--
  The terrain_nav processing graph, shared by robot.launch (live camera) and replay.launch (bag).
  In:  <camera>/left|right/image_raw + camera_info (rectified or raw; stereo_image_proc rectifies)
  Out: <camera>/points2, <camera>/disparity, <camera>/left/image_rect_color,
       /stereo_ground/labelled_cloud, /stereo_ground/ground_plane,
       /terrain_classifier/labels | cost | overlay | confidence | novelty,
       /terrain_costmap/costmap (OccupancyGrid of costmap_layers) | stereo_only,
       /terrain_planner/path | direction | goal, /cmd_vel, /diagnostics, /<node>/status
  Goals: rviz's 2D Nav Goal (/move_base_simple/goal), a NavSatFix on /goal_fix, or the
         move_base action (actionlib: /move_base/goal, cancel, status, feedback, result)
  Live tuning: rosrun dynamic_reconfigure dynparam set /terrain_costmap robot_half_width_m 0.3
         (also /terrain_classifier, /terrain_motor; see each node's "tune" row in the README)
  Model push: rosrun terrain_nav push_model MODEL.json  (or publish it on /terrain_classifier/model)
  one_process:=true: all of it in one node, terrain_perception, on the same topics (no
         <camera>/disparity), each sent only while someone subscribes; its tunable stages are
         /terrain_perception/terrain_costmap, .../terrain_classifier, .../terrain_motor
-->
<launch>
  <arg name="camera" default="stereo" doc="namespace of the stereo camera's topics"/>
  <arg name="one_process" default="false" doc="true: the whole graph in one process (terrain_perception: terrain_stereo and every node below as in-process stages, frames passed by reference, the same topics published while subscribed); false: separate nodes"/>
  <arg name="stereo_in_process" default="false" doc="separate nodes only (one_process:=false): terrain_nav's terrain_stereo (rectify + block matching in one process) in place of Debian's stereo_image_proc, on the same topics"/>
  <arg name="max_depth_m" default="15.0" doc="stereo points farther than this are ignored [m]"/>
  <arg name="camera_pitch_deg" default="20.0" doc="only where /tf has no mount (base_frame -> the camera's optical frame): the camera's downward pitch [deg]"/>
  <arg name="base_frame" default="base_link" doc="the robot frame the camera's mount is read from in /tf, its x-y plane parallel to the ground"/>
  <arg name="base_height_m" default="0.0" doc="height of base_frame's origin above the ground (0: base_footprint, or a base_link on the ground) [m]"/>
  <arg name="stereo_algorithm" default="sgbm" doc="terrain_stereo's matcher: sgbm (semi-global on the half-size pair: dense on asphalt and dirt) or bm (block matching, as stereo_image_proc)"/>
  <arg name="obstacle_height_m" default="0.04" doc="stereo-only obstacle height: the robot's clearance [m]"/>
  <arg name="model" default="" doc="terrain model to start the classifier with; empty: wait for a push"/>
  <arg name="override_height_m" default="0.15" doc="stereo above this is lethal whatever the classifier says (paper 5.2) [m]"/>
  <arg name="robot_half_width_m" default="0.15" doc="obstacles are inflated by this (paper 5.2.1) [m]"/>
  <arg name="map_size_m" default="15.0" doc="side of the rolling cost map [m]"/>
  <arg name="map_resolution_m" default="0.05" doc="cost map cell size [m/cell]"/>
  <arg name="costmap_layers" default="fusion,inflation" doc="the cost map's layers in order, by name (the registry's layers: docs/nodes.md, terrain_costmap ~layers)"/>
  <arg name="gps_datum" default="" doc="LAT,LON[,YAW_DEG] of odom's origin, for GPS goals; empty: none"/>
  <arg name="max_speed_mps" default="0.5" doc="motor speed limit [m/s]"/>
  <arg name="max_turn_rate_radps" default="1.0" doc="motor turn-rate limit [rad/s]"/>
  <arg name="goal_tolerance_m" default="0.3" doc="the motor stops, and a move_base action goal succeeds, this close to the goal [m]"/>
  <arg name="cmd_vel" default="/cmd_vel" doc="where the base takes its Twist commands"/>
  <arg name="classifier_threads" default="1" doc="separate nodes: the classifier's worker threads (0: every core); 1 leaves a core to stereo on a 2-core computer"/>
  <arg name="process_classifier_threads" default="0" doc="one_process: the classifier's worker threads (0: every core; its stages take turns on the cores as frames come, so the classifier may use both while stereo waits)"/>
  <arg name="self_labels" default="false" doc="the classifier also trains online from stereo self-labels (human teaching keeps precedence)"/>
  <arg name="classifier_device" default="auto" doc="where the classifier computes: cpu, gpu (any Vulkan/Metal/DX12 adapter) or auto (a hardware GPU if there is one, else the CPU); same labels either way"/>
  <arg name="backbone" default="efficientnet-lite0" doc="the classifier's features: efficientnet-lite0, paper, or either on a frame shrunk n times (efficientnet-lite0/2: 4x less work, CPU only; models must be trained on the same)"/>

  <group unless="$(arg one_process)">
    <group ns="$(arg camera)">
      <!-- Debian's stereo_image_proc, unchanged: debayer, rectify, block matching, point cloud. -->
      <node unless="$(arg stereo_in_process)" pkg="stereo_image_proc" type="stereo_image_proc" name="stereo_image_proc" output="log">
        <param name="queue_size" value="10"/>
        <param name="approximate_sync" value="false"/>
      </node>
      <!-- Or terrain_nav's own: the same rectify and block matching in one process, the same topics. -->
      <node if="$(arg stereo_in_process)" pkg="terrain_nav" type="terrain_stereo" name="terrain_stereo" output="screen" required="true">
        <param name="max_depth_m" value="$(arg max_depth_m)"/>
        <param name="algorithm" value="$(arg stereo_algorithm)"/>
      </node>
    </group>

    <node pkg="terrain_nav" type="stereo_monitor" name="stereo_monitor" output="screen">
      <remap from="points2" to="$(arg camera)/points2"/>
      <param name="max_depth_m" value="$(arg max_depth_m)"/>
    </node>

    <!-- required: a node of the robot's chain that cannot start (invalid parameters, a model or
         backbone that cannot load) ends the launch, saying why, instead of leaving a graph that
         silently never maps. The monitor only reports, and Debian's stereo_image_proc is not ours. -->
    <node pkg="terrain_nav" type="stereo_ground" name="stereo_ground" output="screen" required="true">
      <remap from="points2" to="$(arg camera)/points2"/>
      <remap from="right/camera_info" to="$(arg camera)/right/camera_info"/>
      <param name="camera_pitch_deg" value="$(arg camera_pitch_deg)"/>
      <param name="base_frame" value="$(arg base_frame)"/>
      <param name="base_height_m" value="$(arg base_height_m)"/>
      <param name="obstacle_height_m" value="$(arg obstacle_height_m)"/>
      <param name="max_range_m" value="$(arg max_depth_m)"/>
    </node>

    <node pkg="terrain_nav" type="terrain_classifier" name="terrain_classifier" output="screen" required="true">
      <remap from="image" to="$(arg camera)/left/image_rect_color"/>
      <param name="model_path" value="$(arg model)"/>
      <param name="self_labels" value="$(arg self_labels)"/>
      <param name="threads" value="$(arg classifier_threads)"/>
      <param name="device" value="$(arg classifier_device)"/>
      <param name="backbone" value="$(arg backbone)"/>
      <remap from="labelled_cloud" to="/stereo_ground/labelled_cloud"/>
      <remap from="camera_info" to="$(arg camera)/left/camera_info"/>
    </node>

    <node pkg="terrain_nav" type="terrain_costmap" name="terrain_costmap" output="screen" required="true">
      <remap from="labelled_cloud" to="/stereo_ground/labelled_cloud"/>
      <remap from="ground_plane" to="/stereo_ground/ground_plane"/>
      <remap from="cost" to="/terrain_classifier/cost"/>
      <remap from="confidence" to="/terrain_classifier/confidence"/>
      <remap from="camera_info" to="$(arg camera)/left/camera_info"/>
      <param name="stereo_obstacle_height_m" value="$(arg obstacle_height_m)"/>
      <param name="override_height_m" value="$(arg override_height_m)"/>
      <param name="robot_half_width_m" value="$(arg robot_half_width_m)"/>
      <param name="size_m" value="$(arg map_size_m)"/>
      <param name="resolution_m" value="$(arg map_resolution_m)"/>
      <param name="layers" value="$(arg costmap_layers)"/>
    </node>

    <node pkg="terrain_nav" type="terrain_planner" name="terrain_planner" output="screen" required="true">
      <remap from="costmap" to="/terrain_costmap/costmap"/>
      <param name="gps_datum" value="$(arg gps_datum)"/>
      <param name="goal_tolerance_m" value="$(arg goal_tolerance_m)"/>
    </node>

    <node pkg="terrain_nav" type="terrain_motor" name="terrain_motor" output="screen" required="true">
      <remap from="path" to="/terrain_planner/path"/>
      <remap from="goal" to="/terrain_planner/goal"/>
      <remap from="odom" to="/odom"/>
      <remap from="cmd_vel" to="$(arg cmd_vel)"/>
      <param name="max_speed_mps" value="$(arg max_speed_mps)"/>
      <param name="max_turn_rate_radps" value="$(arg max_turn_rate_radps)"/>
      <param name="goal_tolerance_m" value="$(arg goal_tolerance_m)"/>
    </node>
  </group>

  <!-- The same graph in one process: each node above as a stage of terrain_perception, under its
       own name (its parameters too: ~terrain_classifier/model_path), terrain_stereo as the stereo. -->
  <node if="$(arg one_process)" pkg="terrain_nav" type="terrain_perception" name="terrain_perception" output="screen" required="true">
    <param name="camera" value="$(arg camera)"/>
    <remap from="/cmd_vel" to="$(arg cmd_vel)"/>
    <param name="terrain_stereo/max_depth_m" value="$(arg max_depth_m)"/>
    <param name="terrain_stereo/algorithm" value="$(arg stereo_algorithm)"/>
    <param name="stereo_monitor/max_depth_m" value="$(arg max_depth_m)"/>
    <param name="stereo_ground/camera_pitch_deg" value="$(arg camera_pitch_deg)"/>
    <param name="stereo_ground/base_frame" value="$(arg base_frame)"/>
    <param name="stereo_ground/base_height_m" value="$(arg base_height_m)"/>
    <param name="stereo_ground/obstacle_height_m" value="$(arg obstacle_height_m)"/>
    <param name="stereo_ground/max_range_m" value="$(arg max_depth_m)"/>
    <param name="terrain_classifier/model_path" value="$(arg model)"/>
    <param name="terrain_classifier/self_labels" value="$(arg self_labels)"/>
    <param name="terrain_classifier/threads" value="$(arg process_classifier_threads)"/>
    <param name="terrain_classifier/device" value="$(arg classifier_device)"/>
    <param name="terrain_classifier/backbone" value="$(arg backbone)"/>
    <param name="terrain_costmap/stereo_obstacle_height_m" value="$(arg obstacle_height_m)"/>
    <param name="terrain_costmap/override_height_m" value="$(arg override_height_m)"/>
    <param name="terrain_costmap/robot_half_width_m" value="$(arg robot_half_width_m)"/>
    <param name="terrain_costmap/size_m" value="$(arg map_size_m)"/>
    <param name="terrain_costmap/resolution_m" value="$(arg map_resolution_m)"/>
    <param name="terrain_costmap/layers" value="$(arg costmap_layers)"/>
    <param name="terrain_planner/gps_datum" value="$(arg gps_datum)"/>
    <param name="terrain_planner/goal_tolerance_m" value="$(arg goal_tolerance_m)"/>
    <param name="terrain_motor/max_speed_mps" value="$(arg max_speed_mps)"/>
    <param name="terrain_motor/max_turn_rate_radps" value="$(arg max_turn_rate_radps)"/>
    <param name="terrain_motor/goal_tolerance_m" value="$(arg goal_tolerance_m)"/>
  </node>
</launch>
