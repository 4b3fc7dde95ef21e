<?xml version="1.0"?>
<package format="2">
  <name>terrain_nav</name>
  <version>0.1.0</version>
  <description>
    Terrain classification and navigation taught by a person in seconds: stereo ground plane,
    ImageNet-pretrained ConvNet features with a fast head, fused cost map, planner and motor
    commands. The nodes are Rust (rosrust); this catkin package builds them with cargo and
    exposes them, the launch files and the rviz config to rosrun/roslaunch.
  </description>
  <maintainer email="terrain_nav@example.org">terrain_nav developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>stereo_image_proc</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>rviz</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>stereo_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>dynamic_reconfigure</exec_depend>
  <exec_depend>actionlib_msgs</exec_depend>
  <exec_depend>move_base_msgs</exec_depend>
</package>
