//! The cost map, planner and motor nodes on a real master, fed bad input with `rostopic pub`:
//! each says what was wrong on its `~status` (and in its log) and keeps running.

use std::time::Duration;
use terrain_replay::RosGraph;

fn publish(g: &RosGraph, topic: &str, ty: &str, yaml: &str) {
    g.output("rostopic", &["pub", "-1", topic, ty, yaml]).unwrap_or_else(|e| panic!("rostopic pub {topic}: {e}"));
}

#[test]
fn bad_input_to_the_navigation_nodes_is_reported_and_survived() {
    let dir = std::env::temp_dir().join(format!("terrain_nav_navigation_nodes_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut g = RosGraph::start(&dir).unwrap();
    g.spawn("costmap", "rosrun", &["terrain_nav", "terrain_costmap"]).unwrap();
    g.spawn("planner", "rosrun", &["terrain_nav", "terrain_planner"]).unwrap();
    g.spawn("motor", "rosrun", &["terrain_nav", "terrain_motor"]).unwrap();
    for (topic, node) in [
        ("cost", "/terrain_costmap"),
        ("labelled_cloud", "/terrain_costmap"),
        ("costmap", "/terrain_planner"),
        ("odom", "/terrain_motor"),
    ] {
        g.wait_for_subscriber(&format!("/{topic}"), node, Duration::from_secs(30)).unwrap();
    }

    // Cost map: a cost image in the wrong encoding, and a plain cloud without heights.
    publish(
        &g,
        "/cost",
        "sensor_msgs/Image",
        "{header: {stamp: {secs: 5}, frame_id: cam}, width: 2, height: 1, encoding: rgb8, step: 6, data: [0,0,0,0,0,0]}",
    );
    let s = g.wait_for_message("/terrain_costmap/status", Duration::from_secs(20), |s| s.contains("ERROR")).unwrap();
    assert!(
        s.contains("dropping classifier image: image encoding") && s.contains("rgb8") && s.contains("mono8)"),
        "{s}"
    );
    publish(&g, "/labelled_cloud", "sensor_msgs/PointCloud2", "{header: {stamp: {secs: 5}, frame_id: cam}, height: 1, width: 1, fields: [{name: x, offset: 0, datatype: 7, count: 1}, {name: y, offset: 4, datatype: 7, count: 1}, {name: z, offset: 8, datatype: 7, count: 1}], point_step: 12, row_step: 12, data: [0,0,0,0,0,0,0,0,0,0,128,63]}");
    let s = g.wait_for_message("/terrain_costmap/status", Duration::from_secs(20), |s| s.contains("height")).unwrap();
    assert!(s.contains("dropping labelled cloud: PointCloud2 has no"), "{s}");
    // A cloud of no time (#39): refused for its stamp, whatever else it holds.
    publish(
        &g,
        "/labelled_cloud",
        "sensor_msgs/PointCloud2",
        "{header: {frame_id: cam}, height: 1, width: 0, point_step: 12}",
    );
    let s =
        g.wait_for_message("/terrain_costmap/status", Duration::from_secs(20), |s| s.contains("stamped 0")).unwrap();
    assert!(s.contains("dropping labelled cloud: stamped 0: no time") && s.contains("clouds_refused 2"), "{s}");

    // Planner: a map in the robot's frame, and a goal in a frame tf does not know.
    publish(&g, "/costmap", "nav_msgs/OccupancyGrid", "{header: {frame_id: base_link}, info: {resolution: 0.1, width: 2, height: 1, origin: {orientation: {w: 1.0}}}, data: [0, 0]}");
    let s = g.wait_for_message("/terrain_planner/status", Duration::from_secs(20), |s| s.contains("ERROR")).unwrap();
    assert!(s.contains("map rejected: it is in frame"), "{s}");
    publish(
        &g,
        "/move_base_simple/goal",
        "geometry_msgs/PoseStamped",
        "{header: {frame_id: map}, pose: {position: {x: 1.0}, orientation: {w: 1.0}}}",
    );
    let s = g
        .wait_for_message("/terrain_planner/status", Duration::from_secs(20), |s| s.contains("goal rejected"))
        .unwrap();
    assert!(s.contains("is unknown to tf"), "{s}");

    // Motor: NaN odometry. Its status shows a rejection for 5 s (then the next tick's line
    // returns), and `rostopic pub -1` alone takes 3 s: listen before publishing.
    g.spawn("motor_status", "rostopic", &["echo", "/terrain_motor/status"]).unwrap();
    g.wait_until(Duration::from_secs(20), "rostopic echo to subscribe", || {
        g.log_of("motor_status").contains("no odometry yet")
    })
    .unwrap();
    publish(
        &g,
        "/odom",
        "nav_msgs/Odometry",
        "{header: {frame_id: odom}, pose: {pose: {position: {x: .nan}, orientation: {w: 1.0}}}}",
    );
    g.wait_until(Duration::from_secs(20), "the motor's rejection", || {
        g.log_of("motor_status").contains("input rejected")
    })
    .unwrap();
    let s = g.log_of("motor_status");
    assert!(s.contains("ERROR: odometry rejected: NaN or zero-quaternion pose"), "{s}");
    assert!(
        s.contains("WARN: stopped: no odometry yet; input rejected: odometry rejected: NaN"),
        "then every tick says it: {s}"
    );
    // ... and the motor keeps commanding zero twist, saying why.
    let twist = g.wait_for_message("/cmd_vel", Duration::from_secs(20), |_| true).unwrap();
    assert!(twist.contains("x: 0.0"), "{twist}");

    for node in ["costmap", "planner", "motor"] {
        assert_eq!(g.exit_status(node), None, "{node} died on bad input:\n{}", g.log_of(node));
    }
    assert!(g.log_of("motor").contains("odometry rejected"), "the error reaches the log too");
    drop(g);
    std::fs::remove_dir_all(&dir).ok();
}
