<!--
  The laptop side (the paper trains on the operator's laptop and uploads to the robot): point
  ROS_MASTER_URI at the robot, then
    roslaunch terrain_nav teach.launch                        (rviz on the robot's topics)
    roslaunch terrain_nav teach.launch model:=/path/model.json   (and push a trained model)
  Train a model from painted strokes with `terrain_nav train` (or the teaching page); pushing
  it again any time swaps it into the running classifier without a restart.
-->
<launch>
  <arg name="model" default="" doc="model file to push to the robot's classifier; empty: none"/>
  <arg name="rviz" default="true" doc="open rviz with rviz/terrain_nav.rviz"/>
  <node if="$(eval model != '')" pkg="terrain_nav" type="push_model" name="push_model" output="screen" args="$(arg model)"/>
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find terrain_nav)/rviz/terrain_nav.rviz"/>
</launch>
