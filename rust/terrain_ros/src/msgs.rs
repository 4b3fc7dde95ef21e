//! The ROS message types terrain_nav uses, generated at build time from the `.msg` files that
//! Debian's `ros-*-msgs` packages install under `/usr/share/<pkg>/msg`.
//!
//! Only the listed types are generated (not everything on the system, as `rosrust_msg` would),
//! which keeps build times down. The build finds the definitions through `ROSRUST_MSG_PATH`
//! (`scripts/env.sh` sets it; `CMAKE_PREFIX_PATH=/usr` also works).
rosrust::rosmsg_include!(
    std_msgs / Header,
    std_msgs / String,
    sensor_msgs / Image,
    sensor_msgs / CameraInfo,
    sensor_msgs / PointCloud2,
    sensor_msgs / PointField,
    stereo_msgs / DisparityImage,
    geometry_msgs / TransformStamped,
    nav_msgs / Odometry,
    nav_msgs / OccupancyGrid,
    nav_msgs / Path,
    geometry_msgs / PoseStamped,
    geometry_msgs / Twist,
    sensor_msgs / NavSatFix,
    tf2_msgs / TFMessage,
    pcl_msgs / ModelCoefficients,
    diagnostic_msgs / DiagnosticArray,
    diagnostic_msgs / DiagnosticStatus,
    diagnostic_msgs / KeyValue,
    dynamic_reconfigure / Config,
    dynamic_reconfigure / ConfigDescription,
    dynamic_reconfigure / Reconfigure,
    actionlib_msgs / GoalID,
    actionlib_msgs / GoalStatus,
    actionlib_msgs / GoalStatusArray,
    move_base_msgs / MoveBaseActionGoal,
    move_base_msgs / MoveBaseActionFeedback,
    move_base_msgs / MoveBaseActionResult
);
