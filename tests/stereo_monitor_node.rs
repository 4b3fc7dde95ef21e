//! The example node on a real master: bad input is reported and survived, bad parameters stop
//! it with a message naming each, and it is found by `rosrun terrain_nav`.

use std::time::Duration;
use terrain_replay::RosGraph;

const CLOUD_FIELDS: &str = "fields: [{name: x, offset: 0, datatype: 7, count: 1}, {name: y, offset: 4, datatype: 7, count: 1}, {name: z, offset: 8, datatype: 7, count: 1}]";

/// A 2x1 cloud of x, y, z float32; `data` as a YAML list of bytes.
fn cloud_yaml(data: &[u8], width: u32) -> String {
    let bytes: Vec<String> = data.iter().map(|b| b.to_string()).collect();
    format!("{{header: {{frame_id: cam}}, height: 1, width: {width}, {CLOUD_FIELDS}, point_step: 12, row_step: {}, is_dense: false, data: [{}]}}", 12 * width, bytes.join(","))
}

fn xyz(points: &[[f32; 3]]) -> Vec<u8> {
    points.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
}

fn work(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("terrain_nav_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn malformed_cloud_is_reported_and_node_keeps_running() {
    let dir = work("monitor_bad_input");
    let mut g = RosGraph::start(&dir).unwrap();
    g.spawn("monitor", "rosrun", &["terrain_nav", "stereo_monitor", "points2:=/cloud"]).unwrap();
    g.wait_for_subscriber("/cloud", "/stereo_monitor", Duration::from_secs(30)).unwrap();

    // Claims two points but carries the bytes of one: a truncated buffer.
    let truncated = cloud_yaml(&xyz(&[[0.0, 0.0, 2.0]]), 2);
    g.output("rostopic", &["pub", "-1", "/cloud", "sensor_msgs/PointCloud2", &truncated]).unwrap();
    let status =
        g.wait_for_message("/stereo_monitor/status", Duration::from_secs(20), |s| s.contains("ERROR")).unwrap();
    assert!(status.contains("malformed cloud: PointCloud2 data is 12 bytes; 2x1 points need 24"), "{status}");
    assert_eq!(g.exit_status("monitor"), None, "node died on bad input:\n{}", g.log_of("monitor"));

    // /diagnostics is not latched: listen before publishing.
    g.spawn("diagnostics", "rostopic", &["echo", "/diagnostics"]).unwrap();
    g.wait_until(Duration::from_secs(20), "rostopic echo to subscribe", || {
        g.output("rostopic", &["info", "/diagnostics"])
            .is_ok_and(|i| i.split("Subscribers:").nth(1).is_some_and(|s| s.contains("/rostopic_")))
    })
    .unwrap();
    // NaN points are dropped, not counted; a good point after the bad input is reported OK.
    let good = cloud_yaml(&xyz(&[[0.0, 0.0, 3.0], [f32::NAN, f32::NAN, f32::NAN]]), 2);
    g.output("rostopic", &["pub", "-1", "/cloud", "sensor_msgs/PointCloud2", &good]).unwrap();
    let status = g.wait_for_message("/stereo_monitor/status", Duration::from_secs(20), |s| s.contains("OK")).unwrap();
    assert!(status.contains("1 points, median 3.0 m"), "{status}");
    g.wait_until(Duration::from_secs(20), "diagnostics of the good cloud", || {
        g.log_of("diagnostics").contains("value: \"3.00\"")
    })
    .unwrap();
    let diag = g.log_of("diagnostics");
    assert!(diag.contains("name: \"terrain_nav: stereo\"") && diag.contains("key: \"depth_median_m\""), "{diag}");
    // The error reached the log a user reads (rosout), not only the status topic.
    assert!(g.log_of("monitor").contains("dropping malformed cloud"), "{}", g.log_of("monitor"));
    drop(g);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn invalid_parameters_stop_the_node_with_every_problem_named() {
    let dir = work("monitor_bad_params");
    let mut g = RosGraph::start(&dir).unwrap();
    g.spawn(
        "monitor",
        "rosrun",
        &["terrain_nav", "stereo_monitor", "_min_valid_fraction:=1.5", "_max_depth_m:=fifteen"],
    )
    .unwrap();
    g.wait_until(Duration::from_secs(30), "stereo_monitor to exit", || g.log_of("monitor").contains("not starting"))
        .unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let status = g.exit_status("monitor").expect("node must exit on invalid parameters");
    assert_eq!(status.code(), Some(2));
    let log = g.log_of("monitor");
    assert!(log.contains("~min_valid_fraction = 1.5 is outside [0, 1]"), "{log}");
    assert!(log.contains("~max_depth_m must be a number, got \"fifteen\""), "{log}");
    drop(g);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn parameters_are_echoed_at_start_up() {
    let dir = work("monitor_echo");
    let mut g = RosGraph::start(&dir).unwrap();
    g.spawn("monitor", "rosrun", &["terrain_nav", "stereo_monitor", "_max_depth_m:=8"]).unwrap();
    g.wait_until(Duration::from_secs(30), "the parameter echo", || {
        g.log_of("monitor").contains("starting with parameters")
    })
    .unwrap();
    let log = g.log_of("monitor");
    assert!(log.contains("~max_depth_m = 8 (set): points farther than this are ignored [m]"), "{log}");
    assert!(log.contains("~min_valid_fraction = 0.2 (default)"), "{log}");
    drop(g);
    std::fs::remove_dir_all(&dir).ok();
}
