//! The paper's loop through the real graph: teach on one frame of the sample bag, push the model
//! to the running classifier over ROS (`push_model`, acknowledged on `~model_info`), replay the
//! bag, and compare the classifier's label images with the simulator's truth.

use terrain_tests::Sample;
use terrain_bag::BagReader;
use terrain_replay::eval::label_error;
use terrain_replay::{replay, sample, ReplayOptions};
use terrain_ros::convert::decode;
use terrain_ros::msgs::std_msgs::String as RosString;

#[test]
fn pushed_model_labels_the_replayed_drive() {
    let s = Sample::open("classifier");
    let model_path = s.save(&sample::teach_model(&s.bag, &s.truth, sample::TEACH_FRAME).unwrap(), "sample_model.json");
    let Sample { bag, truth, work } = s;
    let topics = ["/terrain_classifier/labels", "/terrain_classifier/model_info"];
    let opts = ReplayOptions { push_model: Some(&model_path), ..ReplayOptions::new(&bag, &work, &topics) };
    let mut said = Vec::new();
    let recorded = replay(&opts, |s| {
        eprintln!("[classifier] {s}");
        said.push(s.to_string());
    })
    .unwrap();
    let info: Vec<String> = BagReader::open(&recorded).unwrap().filter_map(|m| m.ok()).filter(|m| m.topic == topics[1]).map(|m| decode::<RosString>(&m.data).unwrap().data).collect();
    // The version acknowledged is the digest of what this push sent (the file plus its nonce).
    let ack = said.iter().find_map(|s| s.strip_prefix("acknowledged: ")).expect("push_model said acknowledged");
    let version = ack.split_whitespace().nth(1).unwrap();
    assert!(info.iter().any(|i| i.starts_with(&format!("model {version} "))), "the classifier never reported the pushed model {version}: {info:?}");
    let r = label_error(&recorded, topics[0], &truth).unwrap();
    eprintln!("[classifier] {r:?}");
    // The classifier drops frames it cannot keep up with (queue 1) on 2 cores beside stereo.
    assert!(r.frames >= 20, "only {} labelled frames", r.frames);
    // Measured 2026-12-12: 134 frames, drivable 0.994, mud 0.924 (which frames get labelled varies).
    assert!(r.drivable_iou > 0.97, "{r:?}");
    assert!(r.mud_iou > 0.85, "{r:?}");
    std::fs::remove_dir_all(&work).ok();
}
