<!--
  The laptop side (the paper trains on the operator's laptop and uploads to the robot). With
  ROS_MASTER_URI pointing at the robot (or on the robot itself):
    roslaunch terrain_nav teach.launch                  then open http://127.0.0.1:8765/
    roslaunch terrain_nav teach.launch bag:=$(rospack find terrain_nav)/data/generated/sample.bag
    roslaunch terrain_nav teach.launch model:=/path/model.json rviz:=false   (just push a model)
  The page shows live camera frames (and the bag's or folder's), takes strokes per class, trains
  in well under a second, shows the overlays, and pushes the model to the robot's classifier,
  which swaps it in without a restart; the page shows its acknowledgement.
-->
<launch>
  <arg name="page" default="true" doc="serve the teaching page"/>
  <arg name="bind" default="127.0.0.1:8765" doc="the page's address; anything but loopback needs token"/>
  <arg name="token" default="" doc="secret the page's requests must carry (?token=...)"/>
  <arg name="bag" default="" doc="a bag to take frames from, besides the live camera"/>
  <arg name="frames_dir" default="" doc="a folder of PNG frames to teach on"/>
  <arg name="camera" default="stereo" doc="namespace of the robot's stereo camera"/>
  <arg name="classifier" default="/terrain_classifier" doc="the robot's classifier node"/>
  <arg name="model" default="" doc="a model file to push to the robot's classifier at start; empty: none"/>
  <arg name="rviz" default="true" doc="open rviz with rviz/terrain_nav.rviz"/>
  <arg name="backbone" default="efficientnet-lite0" doc="features to train on: the robot's classifier's backbone"/>

  <!-- required: a page that cannot start (a bind refused, off loopback without a token) ends the launch, loudly, instead of leaving rviz and push_model up beside nothing. -->
  <node if="$(arg page)" pkg="terrain_nav" type="terrain_teach" name="terrain_teach" output="screen" required="true">
    <remap from="image" to="$(arg camera)/left/image_rect_color"/>
    <remap from="model" to="$(arg classifier)/model"/>
    <remap from="model_info" to="$(arg classifier)/model_info"/>
    <param name="bind" value="$(arg bind)"/>
    <param name="token" value="$(arg token)"/>
    <param name="bag" value="$(arg bag)"/>
    <param name="frames_dir" value="$(arg frames_dir)"/>
    <param name="backbone" value="$(arg backbone)"/>
  </node>
  <node if="$(eval model != '')" pkg="terrain_nav" type="push_model" name="push_model" output="screen" args="$(arg model) $(arg classifier)"/>
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find terrain_nav)/rviz/terrain_nav.rviz"/>
</launch>
