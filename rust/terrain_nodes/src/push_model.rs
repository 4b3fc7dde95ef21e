//! `push_model`: pushes a trained model to the running classifier and waits for its
//! acknowledgement — what the operator's laptop does after training (§4.2 of the paper: "the
//! new classifier was uploaded on to the robot").
//!
//!   rosrun terrain_nav push_model MODEL.json [CLASSIFIER_NODE] [--timeout=SECONDS]
//!   (default /terrain_classifier, 20 s)
//!
//! Each push carries a nonce (a top-level `"push_id"` key the model reader ignores), so the
//! version the classifier acknowledges (the digest of the bytes it received) is this push's
//! own: a latched acknowledgement of an earlier push of the same file never counts (it did,
//! when the classifier could not connect back to a laptop without `ROS_IP`). Exits 0 once
//! `<node>/model_info` reports this push's version, 1 if the classifier rejects this push or
//! does not answer in time (its ~status says why).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use terrain_features::weights::sha256_hex;
use terrain_ros::msgs::std_msgs::String as RosString;

/// The program's whole `main` (`rosrun terrain_nav push_model`).
pub fn main() {
    let all: Vec<String> = rosrust::args().into_iter().skip(1).filter(|a| !a.contains(":=")).collect();
    let (flags, args): (Vec<String>, Vec<String>) = all.into_iter().partition(|a| a.starts_with("--"));
    let mut timeout_s = 20.0;
    for f in &flags {
        match f.strip_prefix("--timeout=").and_then(|s| s.parse::<f64>().ok()).filter(|s| *s > 0.0) {
            Some(s) => timeout_s = s,
            None => {
                eprintln!(
                    "push_model: unknown flag {f} (usage: push_model MODEL.json [CLASSIFIER_NODE] [--timeout=SECONDS])"
                );
                std::process::exit(2);
            }
        }
    }
    let Some(path) = args.first() else {
        eprintln!("usage: push_model MODEL.json [CLASSIFIER_NODE] [--timeout=SECONDS]");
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
    let data = with_push_id(&data);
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
    let _status = rosrust::subscribe(&format!("{node}/status"), 2, move |m: RosString| *s.lock().unwrap() = m.data)
        .expect("subscribe to status");
    let mut publisher = rosrust::publish::<RosString>(&format!("{node}/model"), 1).expect("advertise model");
    publisher.set_latching(true);
    let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
    publisher.wait_for_subscribers(Some(Duration::from_secs(10))).ok();
    publisher.send(RosString { data }).expect("publish model");
    println!(
        "pushed {path} (model {version}, {} bytes) to {node}",
        std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
    );
    while Instant::now() < deadline && rosrust::is_ok() {
        if let Some(info) = acked.lock().unwrap().clone() {
            println!("acknowledged: {info}");
            return;
        }
        let st = status.lock().unwrap().clone();
        if st.starts_with(&format!("ERROR: rejected pushed model {version}")) {
            eprintln!("push_model: {node} {st}");
            std::process::exit(1);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!(
        "push_model: no acknowledgement of this push from {node} within {timeout_s} s (last status: {:?}). If the classifier runs on another machine, set ROS_IP (or ROS_HOSTNAME) here to an address the robot can reach: it connects back to this process to fetch the model",
        status.lock().unwrap()
    );
    std::process::exit(1);
}

/// The model text with a fresh `"push_id"` first in its top-level object (text that is no JSON
/// object goes as it is: the classifier rejects it and says why).
fn with_push_id(model: &str) -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let nonce = &sha256_hex(format!("{nanos} {}", std::process::id()).as_bytes())[..16];
    match model.trim_start().strip_prefix('{') {
        Some(rest) if rest.trim_start().starts_with('"') => format!("{{\"push_id\":\"{nonce}\",{rest}"),
        _ => model.to_string(),
    }
}
