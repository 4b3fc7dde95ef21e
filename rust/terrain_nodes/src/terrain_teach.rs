//! The teach node (the laptop side): serves the teaching page (`terrain_teach`) on its own
//! thread, feeds it frames — live from the camera topic, and/or from a bag or a folder of PNGs —
//! publishes a trained model to the robot's classifier on Push, and shows the classifier's
//! acknowledgement (`~model_info`) on the page.

use std::sync::{Arc, Mutex};
use terrain_ros::bus::Level;
use terrain_ros::msg_convert::{decode, rgb_from_image};
use terrain_ros::msgs::sensor_msgs::Image;
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::params::Params;
use terrain_ros::{Bus, Publisher, Subscription};
use terrain_teach::{Robot, ServerConfig, TeachState};

/// Live frames (remap to the rectified left colour image).
pub const TOPIC_IMAGE: &str = "image";
/// Where pushed models go (remap to `/terrain_classifier/model`).
pub const TOPIC_MODEL: &str = "model";
/// The classifier's acknowledgement (remap to `/terrain_classifier/model_info`).
pub const TOPIC_MODEL_INFO: &str = "model_info";

#[derive(Debug, Clone, PartialEq)]
pub struct TeachParams {
    pub server: ServerConfig,
    pub store_dir: String,
    pub backbone: String,
    pub backbone_weights: String,
    pub bag: String,
    pub bag_topic: String,
    pub bag_every: usize,
    pub max_frames: usize,
    pub frames_dir: String,
    pub live_every_s: f64,
}

impl TeachParams {
    pub fn read(p: &mut Params) -> Self {
        let home = std::env::var("ROS_HOME")
            .or_else(|_| std::env::var("HOME").map(|h| format!("{h}/.ros")))
            .unwrap_or_else(|_| ".".into());
        let server = ServerConfig {
            bind: p.string(
                "bind",
                "127.0.0.1:8765",
                "address of the teaching page (IP:PORT); anything but loopback needs ~token",
            ),
            token: p.string(
                "token",
                "",
                "secret every request must carry (?token= or X-Terrain-Token); required off loopback",
            ),
        };
        if let Err(e) = server.address() {
            p.invalid(format!("~bind: {e}"));
        }
        TeachParams {
            server,
            store_dir: p.string(
                "store_dir",
                &format!("{home}/terrain_teach"),
                "where label sets and models are saved by name",
            ),
            backbone: p.string("backbone", "efficientnet-lite0", "feature extractor: must be the robot classifier's"),
            backbone_weights: p.string(
                "backbone_weights",
                "",
                "backbone weights (.safetensors); empty: the shipped ones",
            ),
            bag: p.string("bag", "", "a bag to take frames from; empty: none"),
            bag_topic: p.string("bag_topic", "/stereo/left/image_raw", "the bag's (rectified) left image topic"),
            bag_every: p.i64("bag_every", 20, "take every n-th image of the bag", (1, 100_000)) as usize,
            max_frames: p.i64("max_frames", 11, "frames taken from the bag or the folder at most", (1, 200)) as usize,
            frames_dir: p.string("frames_dir", "", "a folder of PNG frames to teach on; empty: none"),
            live_every_s: p.f64("live_every_s", 1.0, "a live frame is added at most this often [s]", (0.0, 3600.0)),
        }
    }
}

/// Pushes over the bus.
struct BusRobot(Mutex<Box<dyn Publisher<RosString>>>);

impl Robot for BusRobot {
    fn push(&self, model_json: &str) -> Result<(), String> {
        self.0.lock().unwrap().publish(RosString { data: model_json.into() }).map_err(|e| e.to_string())
    }
}

fn load_frames(state: &mut TeachState, p: &TeachParams) -> Result<usize, String> {
    let mut n = 0;
    if !p.bag.is_empty() {
        let name = std::path::Path::new(&p.bag).file_name().map_or(p.bag.clone(), |f| f.to_string_lossy().into_owned());
        let mut k = 0;
        for m in
            terrain_bag::BagReader::open(std::path::Path::new(&p.bag)).map_err(|e| format!("bag {}: {e}", p.bag))?
        {
            let m = m.map_err(|e| format!("bag {}: {e}", p.bag))?;
            if m.topic != p.bag_topic {
                continue;
            }
            k += 1;
            if (k - 1) % p.bag_every != 0 {
                continue;
            }
            let img: Image = decode(&m.data).map_err(|e| format!("bag {}: {e}", p.bag))?;
            let (w, h, rgb) = rgb_from_image(&img).map_err(|e| format!("bag {}: {e}", p.bag))?;
            state.add_frame(
                rgb,
                w,
                h,
                format!("bag {name} stamp {}.{:09}", img.header.stamp.sec, img.header.stamp.nsec),
                false,
            );
            n += 1;
            if n >= p.max_frames {
                break;
            }
        }
    }
    if !p.frames_dir.is_empty() {
        let mut files: Vec<_> = std::fs::read_dir(&p.frames_dir)
            .map_err(|e| format!("{}: {e}", p.frames_dir))?
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        files.sort();
        for f in files.into_iter().take(p.max_frames) {
            let img = image::open(&f).map_err(|e| format!("{}: {e}", f.display()))?.into_rgb8();
            let (w, h) = (img.width() as usize, img.height() as usize);
            state.add_frame(img.into_raw(), w, h, format!("folder {}", f.display()), false);
            n += 1;
        }
    }
    Ok(n)
}

/// Starts the page and wires it to `bus`; keep the subscriptions alive while the node runs.
/// Returns them and the page's address.
pub fn start<B: Bus>(bus: &B, params: TeachParams) -> Result<(Vec<Subscription>, std::net::SocketAddr), String> {
    let weights = if params.backbone_weights.is_empty() {
        terrain_features::backbone::default_weights_for(&params.backbone)
    } else {
        params.backbone_weights.clone().into()
    };
    let backbone =
        terrain_features::backbone::by_name(&params.backbone, &weights).map_err(|e| format!("backbone: {e}"))?;
    let mut state = TeachState::new(backbone, params.store_dir.clone().into());
    let loaded = load_frames(&mut state, &params)?;
    let state = Arc::new(Mutex::new(state));
    let robot = Arc::new(BusRobot(Mutex::new(bus.publisher(TOPIC_MODEL, 1, false).map_err(|e| e.to_string())?)));
    let addr = terrain_teach::serve(&params.server, state.clone(), robot)?;
    bus.log(
        Level::Info,
        &format!("teaching page at http://{addr}/ ({loaded} frames loaded; label sets in {})", params.store_dir),
    );
    let (s1, b1) = (state.clone(), bus.clone());
    let mut last_live = f64::NEG_INFINITY;
    let every = params.live_every_s;
    let live = bus
        .subscribe(TOPIC_IMAGE, 1, move |m: Image| {
            let t = m.header.stamp.seconds();
            if (t - last_live).abs() < every {
                return;
            }
            match rgb_from_image(&m) {
                Ok((w, h, rgb)) => {
                    last_live = t;
                    s1.lock().unwrap().add_frame(
                        rgb,
                        w,
                        h,
                        format!("live {}.{:09}", m.header.stamp.sec, m.header.stamp.nsec),
                        true,
                    );
                }
                Err(e) => b1.log(Level::Error, &format!("dropping live frame: {e}")),
            }
        })
        .map_err(|e| e.to_string())?;
    let s2 = state;
    let ack = bus
        .subscribe(TOPIC_MODEL_INFO, 2, move |m: RosString| s2.lock().unwrap().robot = Some(m.data))
        .map_err(|e| e.to_string())?;
    Ok((vec![live, ack], addr))
}

/// The node's contract ([`crate::node::Node`]): what its binary, the one process and the
/// offline run start.
pub struct TerrainTeach;

/// The program `terrain_teach` (on the laptop, with the teaching page).
pub fn main() {
    crate::run::node_main::<TerrainTeach>()
}

impl crate::node::Node for TerrainTeach {
    const NAME: &'static str = "terrain_teach";
    type Params = TeachParams;
    fn read(p: &mut terrain_ros::params::Params) -> TeachParams {
        TeachParams::read(p)
    }
    fn start<B: Bus>(bus: &B, params: TeachParams) -> Result<crate::node::Running<TeachParams>, String> {
        use crate::node::Running;
        start(bus, params).map(|(subscriptions, _page)| Running::reacting(subscriptions))
    }
}
