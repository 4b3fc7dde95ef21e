//! The shipped sample bag as ROS's own tools see it.

use terrain_replay::sample;
use terrain_replay::RosGraph;

fn run(program: &str, args: &[&str]) -> String {
    let out = std::process::Command::new(program).args(args).output().unwrap();
    assert!(out.status.success(), "{program} {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn rosbag_info_lists_the_sensor_topics() {
    let (bag, _) = sample::ensure_sample(|_, _| {}).unwrap();
    let info = run("rosbag", &["info", bag.to_str().unwrap()]);
    for (topic, ty) in [
        ("/stereo/left/image_raw", "sensor_msgs/Image"),
        ("/stereo/left/camera_info", "sensor_msgs/CameraInfo"),
        ("/stereo/right/image_raw", "sensor_msgs/Image"),
        ("/stereo/right/camera_info", "sensor_msgs/CameraInfo"),
        ("/tf", "tf2_msgs/TFMessage"),
        ("/odom", "nav_msgs/Odometry"),
    ] {
        let line = info.lines().find(|l| l.contains(topic)).unwrap_or_else(|| panic!("{topic} missing:\n{info}"));
        assert!(line.contains("201 msgs") && line.contains(ty), "{line}");
    }
    assert!(info.contains("duration:    20.0s"), "{info}");
}

#[test]
fn message_md5_sums_agree_with_rosmsg() {
    for ty in ["sensor_msgs/Image", "sensor_msgs/CameraInfo", "tf2_msgs/TFMessage", "nav_msgs/Odometry"] {
        let ours = terrain_sim::rosmsg::spec(ty);
        assert_eq!(run("rosmsg", &["md5", ty]).trim(), ours.md5sum(), "{ty}");
    }
}

#[test]
fn rostopic_reads_the_calibration_and_tf_chain() {
    let (bag, _) = sample::ensure_sample(|_, _| {}).unwrap();
    let bag = bag.to_str().unwrap();
    // `rostopic echo -b` needs a master even for a bag: give it a private one.
    let dir = std::env::temp_dir().join(format!("terrain_nav_bagtools_{}", std::process::id()));
    let g = RosGraph::start(&dir).unwrap();
    let right = g.output("rostopic", &["echo", "-b", bag, "-n", "1", "/stereo/right/camera_info"]).unwrap();
    // P carries Tx = -fx * baseline = -525 * 0.12.
    assert!(right.contains("P: [525.0, 0.0, 319.5, -63.0"), "{right}");
    let tf = g.output("rostopic", &["echo", "-b", bag, "-n", "1", "/tf"]).unwrap();
    for frame in
        ["child_frame_id: \"base_link\"", "child_frame_id: \"camera_link\"", "child_frame_id: \"camera_left_optical\""]
    {
        assert!(tf.contains(frame), "{frame} missing:\n{tf}");
    }
    drop(g);
    std::fs::remove_dir_all(&dir).ok();
}
