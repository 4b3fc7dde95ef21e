//! Pushes a trained model to the running classifier and waits for its acknowledgement — what the
//! operator's laptop does after training (§4.2 of the paper: "the new classifier was uploaded on
//! to the robot").
//!
//!   rosrun terrain_nav push_model MODEL.json [CLASSIFIER_NODE]   (default /terrain_classifier)
//!
//! Exits 0 once `<node>/model_info` reports the pushed model's version, 1 if the classifier
//! rejects it or does not answer within 20 s (its ~status says why).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use terrain_features::weights::sha256_hex;
use terrain_ros::msgs::std_msgs::String as RosString;

fn main() {
    let args: Vec<String> = rosrust::args().into_iter().skip(1).filter(|a| !a.contains(":=")).collect();
    let Some(path) = args.first() else {
        eprintln!("usage: push_model MODEL.json [CLASSIFIER_NODE]");
        std::process::exit(2);
    };
    let node = args.get(1).cloned().unwrap_or_else(|| "/terrain_classifier".into());
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("push_model: {path}: {e}");
            std::process::exit(2);
        }
    };
    let data = match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(_) => {
            eprintln!("push_model: {path} is not a text (JSON) model file");
            std::process::exit(2);
        }
    };
    let version = sha256_hex(data.as_bytes())[..16].to_string();
    rosrust::init("push_model");
    let acked = Arc::new(Mutex::new(None::<String>));
    let status = Arc::new(Mutex::new(String::new()));
    let (a, s) = (acked.clone(), status.clone());
    let want = version.clone();
    let _info = rosrust::subscribe(&format!("{node}/model_info"), 2, move |m: RosString| {
        if m.data.starts_with(&format!("model {want} ")) {
            *a.lock().unwrap() = Some(m.data);
        }
    })
    .expect("subscribe to model_info");
    let _status = rosrust::subscribe(&format!("{node}/status"), 2, move |m: RosString| *s.lock().unwrap() = m.data).expect("subscribe to status");
    let mut publisher = rosrust::publish::<RosString>(&format!("{node}/model"), 1).expect("advertise model");
    publisher.set_latching(true);
    let deadline = Instant::now() + Duration::from_secs(20);
    publisher.wait_for_subscribers(Some(Duration::from_secs(10))).ok();
    publisher.send(RosString { data }).expect("publish model");
    println!("pushed {path} (model {version}, {} bytes) to {node}", std::fs::metadata(path).map(|m| m.len()).unwrap_or(0));
    while Instant::now() < deadline && rosrust::is_ok() {
        if let Some(info) = acked.lock().unwrap().clone() {
            println!("acknowledged: {info}");
            return;
        }
        let st = status.lock().unwrap().clone();
        if st.starts_with("ERROR: rejected pushed model") {
            eprintln!("push_model: {node} {st}");
            std::process::exit(1);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!("push_model: no acknowledgement from {node} within 20 s (last status: {:?})", status.lock().unwrap());
    std::process::exit(1);
}
