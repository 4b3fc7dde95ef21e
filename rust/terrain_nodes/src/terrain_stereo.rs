//! In-process stereo (#15): the left and right `image_raw` with their `camera_info`, rectified
//! (`terrain_geometry::rectify`), matched by OpenCV's block matcher as `stereo_image_proc` does
//! (or semi-global matching), and published as an organized `points2` cloud in the left optical
//! frame, NaN where there is no depth — the same cloud the rest of the graph takes from
//! Debian's `stereo_image_proc`, without its nodelets. The four inputs are paired by exact
//! stamp (message_filters' exact-time policy, [`crate::stamp_sync::Assembler`]); bad input is
//! reported and the node goes on.

use crate::report::{kv, LogOnChange, Reporter};
use crate::stamp_sync::Assembler;
use std::sync::{Arc, Mutex};
use terrain_core::{PointCloud, StereoCamera};
use terrain_geometry::rectify::{Calibration, RectifyMap};
use terrain_geometry::stereo::{cloud_of, grey, match_pair, SgbmParams};
use terrain_ros::bus::Level;
use terrain_ros::msg_convert::{camera_from_info, image_msg, organized_cloud_msg, rgb_from_image};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, Image, PointCloud2};
use terrain_ros::params::Params;
use terrain_ros::sense::{frame_stamp_problem, stereo_pair_problem};
use terrain_ros::{Bus, BusError, Publisher, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

pub const TOPIC_LEFT_IMAGE: &str = "left/image_raw";
pub const TOPIC_LEFT_INFO: &str = "left/camera_info";
pub const TOPIC_RIGHT_IMAGE: &str = "right/image_raw";
pub const TOPIC_RIGHT_INFO: &str = "right/camera_info";
/// The cloud, as `stereo_image_proc`'s `points2`.
pub const TOPIC_POINTS: &str = "points2";
/// The rectified left image in colour (`rgb8`), as `stereo_image_proc`'s: what the classifier
/// labels.
pub const TOPIC_LEFT_RECT: &str = "left/image_rect_color";

/// Stamps whose four parts may be incomplete at once.
const INCOMPLETE_FRAMES: usize = 4;

#[derive(Debug, Clone, PartialEq)]
pub struct StereoParams {
    pub matching: SgbmParams,
    pub max_depth_m: f64,
}

impl StereoParams {
    pub fn read(p: &mut Params) -> Self {
        let algorithm = p.string(
            "algorithm",
            "sgbm",
            "sgbm: semi-global matching (OpenCV's 3-way SGBM; fills weak texture such as asphalt and dirt); bm: block matching, as stereo_image_proc",
        );
        if !matches!(algorithm.as_str(), "bm" | "sgbm") {
            p.invalid(format!("~algorithm = {algorithm:?}: bm or sgbm"));
        }
        // Each matcher's own defaults: block matching as stereo_image_proc runs it, semi-global
        // matching as docs/geometry.md measured it on real pairs.
        let d = if algorithm == "bm" { SgbmParams::default() } else { SgbmParams::semi_global_half() };
        let num_disparities = p.i64(
            "disparity_range",
            d.num_disparities as i64,
            "disparities searched, a multiple of 16 [px]",
            (16, 512),
        ) as i32;
        if num_disparities % 16 != 0 {
            p.invalid(format!("~disparity_range = {num_disparities}: a multiple of 16"));
        }
        let block_size = p.i64(
            "correlation_window_size",
            d.block_size as i64,
            "matching window, odd (default 5 for sgbm, 15 for bm) [px]",
            (3, 255),
        ) as i32;
        if block_size % 2 == 0 {
            p.invalid(format!("~correlation_window_size = {block_size}: odd"));
        }
        StereoParams {
            matching: SgbmParams {
                min_disparity: p.i64(
                    "min_disparity",
                    d.min_disparity as i64,
                    "smallest disparity searched [px]",
                    (-128, 128),
                ) as i32,
                num_disparities,
                block_size,
                uniqueness_ratio: p.i64(
                    "uniqueness_ratio",
                    d.uniqueness_ratio as i64,
                    "a match must beat the next best by this much (default 5 for sgbm, 10 for bm) [%]",
                    (0, 100),
                ) as i32,
                speckle_window_size: p.i64(
                    "speckle_size",
                    d.speckle_window_size as i64,
                    "disparity blobs smaller than this are removed [px]",
                    (0, 10000),
                ) as i32,
                speckle_range: p.i64(
                    "speckle_range",
                    d.speckle_range as i64,
                    "disparity spread within one blob [px]",
                    (0, 64),
                ) as i32,
                block_matching: algorithm == "bm",
                p1_per_px: d.p1_per_px,
                p2_per_px: d.p2_per_px,
                downscale: p.i64(
                    "downscale",
                    d.downscale as i64,
                    "match the pair shrunk this many times (default 2 for sgbm, 1 for bm; 2: a quarter of the pixels, the cloud keeps the image's layout with a point per block)",
                    (1, 4),
                ) as u32,
                threads: p.i64(
                    "matching_threads",
                    d.threads as i64,
                    "threads block matching runs on (0: every core); one leaves the other cores to the classifier, as a second costs more CPU than the time it saves",
                    (0, 256),
                ) as i32,
            },
            max_depth_m: p.f64("max_depth_m", 15.0, "points farther than this are not published [m]", (0.5, 1000.0)),
        }
    }
}

/// One stamp's four parts.
#[derive(Default)]
struct Frame {
    left: Option<Image>,
    right: Option<Image>,
    left_info: Option<CameraInfo>,
    right_info: Option<CameraInfo>,
}

impl Frame {
    fn complete(&self) -> bool {
        self.missing().is_empty()
    }

    /// The parts that have not come.
    fn missing(&self) -> Vec<&'static str> {
        let have = [
            (self.left.is_some(), "left image"),
            (self.right.is_some(), "right image"),
            (self.left_info.is_some(), "left camera_info"),
            (self.right_info.is_some(), "right camera_info"),
        ];
        have.iter().filter(|(got, _)| !got).map(|(_, what)| *what).collect()
    }
}

/// A calibration's rectification maps, kept while the calibration stays the same (a
/// camera_info comes with every frame; the maps are made once).
struct Rectifiers {
    calibrations: [(Calibration, String); 2],
    left: RectifyMap,
    right: RectifyMap,
}

/// What of a camera_info rectification depends on: the calibration and its distortion model.
fn calibration(i: &CameraInfo) -> (Calibration, String) {
    let c = Calibration { width: i.width, height: i.height, k: i.K, d: i.D.clone(), r: i.R, p: i.P };
    (c, i.distortion_model.clone())
}

struct StereoNode {
    params: StereoParams,
    frames: Assembler<rosrust::Time, Frame>,
    rectifiers: Option<Rectifiers>,
    points: Box<dyn Publisher<PointCloud2>>,
    left_rect: Box<dyn Publisher<Image>>,
    reporter: Reporter,
    faults: LogOnChange,
}

impl StereoNode {
    fn part<B: Bus>(&mut self, bus: &B, stamp: rosrust::Time, put: impl FnOnce(&mut Frame)) {
        // A part of no time pairs with nothing and would stamp its cloud with none (#39).
        if let Some(why) = frame_stamp_problem(stamp) {
            self.reporter.count("parts_refused");
            return self.reporter.problem(
                bus,
                stamp,
                "stereo",
                DiagnosticStatus::ERROR,
                &format!("dropping a part: {why}"),
            );
        }
        let frame = self.frames.entry(stamp, Frame::default);
        put(frame);
        let complete = frame.complete();
        for (old, parts) in self.frames.given_up() {
            self.reporter.count("unpaired_frames");
            let what = format!(
                "dropped the frame of {:.3} s unpaired: {} never came while {INCOMPLETE_FRAMES} newer frames started",
                old.seconds(),
                parts.missing().join(", ")
            );
            self.reporter.problem(bus, old, "stereo", DiagnosticStatus::WARN, &what);
        }
        if complete {
            let frame = self.frames.take(stamp).expect("just completed");
            if let Err(e) = self.process(bus, frame) {
                self.reporter.count("frames_refused");
                self.faults.log(bus, Level::Error, format!("dropping stereo frame: {e}"));
                self.reporter.report(bus, stamp, "stereo", DiagnosticStatus::ERROR, &e, vec![]);
            }
        }
    }

    fn process<B: Bus>(&mut self, bus: &B, f: Frame) -> Result<(), String> {
        let t0 = std::time::Instant::now();
        let (left, right) = (f.left.unwrap(), f.right.unwrap());
        let (li, ri) = (f.left_info.unwrap(), f.right_info.unwrap());
        // A pair that is no pair (NaN intrinsics, another size on the right, a baseline of
        // 1e308 m) is refused with its reason: matched, it would give a cloud that is wrong.
        if let Some(why) = stereo_pair_problem(&li, &ri) {
            return Err(why);
        }
        let camera = camera_from_info(&li).map_err(|e| format!("left camera_info: {e}"))?;
        let baseline_m = -ri.P[3] / ri.P[0];
        if left.encoding != right.encoding {
            return Err(format!("the left image is {}, the right {}", left.encoding, right.encoding));
        }
        let (w, h, rgb) = rgb_from_image(&left).map_err(|e| format!("left image: {e}"))?;
        let (rw, rh, rgb_r) = rgb_from_image(&right).map_err(|e| format!("right image: {e}"))?;
        for (what, iw, ih, info) in [("left", w, h, &li), ("right", rw, rh, &ri)] {
            if (iw as u32, ih as u32) != (info.width, info.height) {
                return Err(format!("{what} image is {iw}x{ih} but its camera_info {}x{}", info.width, info.height));
            }
        }
        let calibrations = [calibration(&li), calibration(&ri)];
        if self.rectifiers.as_ref().is_none_or(|r| r.calibrations != calibrations) {
            let map = |(c, model): &(Calibration, String)| RectifyMap::new(c, model).map_err(|e| e.to_string());
            let (left, right) = (map(&calibrations[0])?, map(&calibrations[1])?);
            self.rectifiers = Some(Rectifiers { calibrations, left, right });
        }
        let r = self.rectifiers.as_ref().expect("just made");
        let (gl, gr) = (r.left.apply(&grey(&rgb), 1), r.right.apply(&grey(&rgb_r), 1));
        let mut header = left.header.clone();
        header.frame_id = li.header.frame_id.clone();
        // The rectified colour image (one pass of the left map; the raw pixels themselves when
        // rectifying changes nothing) goes out before matching: the classifier, which needs
        // only it, labels the frame while the pair is matched.
        let rect_rgb = if r.left.is_identity() { rgb } else { r.left.apply(&rgb, 3) };
        if let Err(e) = self.left_rect.publish(image_msg(header.clone(), w, h, "rgb8", rect_rgb)) {
            bus.log(Level::Warn, &e.to_string());
        }
        let d = match_pair(&gl, &gr, w as u32, h as u32, &self.params.matching).map_err(|e| e.to_string())?;
        let stereo = StereoCamera { left: camera, baseline_m };
        // Organized at the size matched: a shrunk pair gives a cloud of its own size, as a depth
        // camera of that resolution would (a quarter of the bytes to pass on).
        let cloud: PointCloud = cloud_of(&d, &stereo, self.params.max_depth_m as f32);
        let valid = cloud.len();
        let matched = (d.width * d.height) as f64;
        if let Err(e) = self.points.publish(organized_cloud_msg(&cloud, header)) {
            bus.log(Level::Warn, &e.to_string());
        }
        let message = format!("{:.0}% of pixels with depth", 100.0 * valid as f64 / matched.max(1.0));
        let values = vec![
            kv("points", valid),
            kv("rectified", !(r.left.is_identity() && r.right.is_identity())),
            kv("latency_ms", format!("{:.1}", t0.elapsed().as_secs_f64() * 1e3)),
        ];
        // No depth at all is no OK: the frame's cloud is empty (a lens cap, a pair out of step).
        let level = if valid == 0 { DiagnosticStatus::WARN } else { DiagnosticStatus::OK };
        let message = if valid == 0 { format!("no pixel has depth ({message})") } else { message };
        self.reporter.report(bus, left.header.stamp, "stereo", level, &message, values);
        Ok(())
    }
}

/// Wires the node to `bus`; keep the returned subscriptions alive while it runs.
pub fn start<B: Bus>(bus: &B, params: StereoParams) -> Result<Vec<Subscription>, BusError> {
    let node = Arc::new(Mutex::new(StereoNode {
        params,
        frames: Assembler::new(INCOMPLETE_FRAMES),
        rectifiers: None,
        points: bus.publisher(TOPIC_POINTS, 2, false)?,
        left_rect: bus.publisher(TOPIC_LEFT_RECT, 2, false)?,
        reporter: Reporter::new(bus, "terrain_nav: stereo matching")?,
        faults: LogOnChange::default(),
    }));
    let (n1, n2, n3, n4) = (node.clone(), node.clone(), node.clone(), node.clone());
    let (b1, b2, b3, b4) = (bus.clone(), bus.clone(), bus.clone(), bus.clone());
    let subs = vec![
        bus.subscribe(TOPIC_LEFT_IMAGE, 5, move |m: Image| {
            crate::guard::call(&n1, &b1, "a left image", |n| n.part(&b1, m.header.stamp, |f| f.left = Some(m)))
        })?,
        bus.subscribe(TOPIC_RIGHT_IMAGE, 5, move |m: Image| {
            crate::guard::call(&n2, &b2, "a right image", |n| n.part(&b2, m.header.stamp, |f| f.right = Some(m)))
        })?,
        bus.subscribe(TOPIC_LEFT_INFO, 5, move |m: CameraInfo| {
            crate::guard::call(&n3, &b3, "a left camera_info", |n| {
                n.part(&b3, m.header.stamp, |f| f.left_info = Some(m))
            })
        })?,
        bus.subscribe(TOPIC_RIGHT_INFO, 5, move |m: CameraInfo| {
            crate::guard::call(&n4, &b4, "a right camera_info", |n| {
                n.part(&b4, m.header.stamp, |f| f.right_info = Some(m))
            })
        })?,
    ];
    let mut n = node.lock().unwrap_or_else(|e| e.into_inner());
    for s in &subs {
        n.reporter.watch("parts_skipped", s);
    }
    drop(n);
    Ok(subs)
}

/// The node's contract ([`crate::node::Node`]): what its binary, the one process and the
/// offline run start.
pub struct TerrainStereo;

impl crate::node::Node for TerrainStereo {
    const NAME: &'static str = "terrain_stereo";
    type Params = StereoParams;
    fn read(p: &mut terrain_ros::params::Params) -> StereoParams {
        StereoParams::read(p)
    }
    fn start<B: Bus>(bus: &B, params: StereoParams) -> Result<crate::node::Running<StereoParams>, String> {
        use crate::node::Running;
        start(bus, params).map(Running::reacting).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests;
