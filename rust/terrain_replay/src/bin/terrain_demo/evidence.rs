//! What the main job judges and shows of the stereo stage's frames: every cloud's depth and
//! height labels against the truth, and at three picked stamps the PNG snapshots (rectified
//! left image, depth, depth error, height labels, the classifier's overlay). Fed one message at
//! a time, from a recording or from the offline pass, so no cloud has to touch the disk.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use terrain_bag::{BagReader, Time};
use terrain_nodes::offline::{run_bag, OfflineOptions};
use terrain_nodes::pipeline::PipelineParams;
use terrain_replay::snapshots::{depth_image, label_overlay, rgb_from_msg, save_colormap};
use terrain_replay::stamp::bag_time;
use terrain_replay::truth_eval::{DepthError, DepthReport, GroundError, GroundReport};
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::pcl_msgs::ModelCoefficients;
use terrain_ros::msgs::sensor_msgs::{Image, PointCloud2};
use terrain_ros::params::ParamValue;
use terrain_sim::scene::Class;
use terrain_sim::truth::TruthSet;

pub const POINTS: &str = "/stereo/points2";
pub const LABELLED: &str = "/stereo_ground/labelled_cloud";
pub const PLANE: &str = "/stereo_ground/ground_plane";
pub const LEFT: &str = "/stereo/left/image_rect_color";
pub const OVERLAY: &str = "/terrain_classifier/overlay";
/// What the offline pass makes again instead of the recording: ~20 MB a frame together.
pub const HEAVY_TOPICS: &[&str] = &[POINTS, LABELLED, LEFT, OVERLAY];

/// Within 8 m, where the sample's stereo is meant to be judged; obstacles over 19 cm (the 15 cm
/// threshold plus its own noise).
const MAX_DEPTH_M: f32 = 8.0;
const OBSTACLE_TRUTH_M: f32 = 0.19;

pub struct Evidence<'t> {
    out: PathBuf,
    /// Stamps of the clouds and of the overlays to snapshot.
    picks: Vec<Time>,
    overlay_picks: Vec<Time>,
    truth: Option<&'t TruthSet>,
    intrinsics: Option<(f64, f64, f64, f64)>,
    depth: Option<DepthError<'t>>,
    ground: Option<GroundError<'t>>,
    left: Vec<Option<image::RgbImage>>,
    labelled: Vec<Option<PointCloud2>>,
    pub written: Vec<PathBuf>,
}

impl<'t> Evidence<'t> {
    pub fn new(
        out: &Path,
        picks: Vec<Time>,
        overlay_picks: Vec<Time>,
        truth: Option<&'t TruthSet>,
        intrinsics: Option<(f64, f64, f64, f64)>,
    ) -> Self {
        let ground = [Class::Gravel as u8, Class::ShortGrass as u8, Class::Mud as u8];
        Evidence {
            out: out.to_path_buf(),
            left: vec![None; picks.len()],
            labelled: vec![None; picks.len()],
            picks,
            overlay_picks,
            truth,
            intrinsics,
            depth: truth.map(|t| DepthError::new(t, &ground, MAX_DEPTH_M)),
            ground: truth.map(|t| GroundError::new(t, OBSTACLE_TRUTH_M, MAX_DEPTH_M)),
            written: Vec::new(),
        }
    }

    fn pick(&self, header: &terrain_ros::msgs::std_msgs::Header) -> Option<usize> {
        let t = bag_time(header);
        self.picks.iter().position(|&p| p == t)
    }

    fn save_png(&mut self, img: &image::RgbImage, name: String) -> Result<()> {
        let p = self.out.join(name);
        terrain_core::atomic::save_png_atomic(img, &p)?;
        self.written.push(p);
        Ok(())
    }

    pub fn cloud(&mut self, msg: &PointCloud2) -> Result<()> {
        if let Some(d) = &mut self.depth {
            d.add(msg)?;
        }
        let Some(k) = self.pick(&msg.header) else { return Ok(()) };
        let (w, h, depth) = depth_image(msg)?;
        let p = self.out.join(format!("stereo_depth_{k}.png"));
        save_colormap(&p, w, h, &depth, 0.0, 15.0)?;
        self.written.push(p);
        let Some(t) = self.truth else { return Ok(()) };
        if let Some(f) = t.frame_at(bag_time(&msg.header)) {
            let truth_depth = t.depth_m(f)?;
            let err: Vec<f32> = depth
                .iter()
                .zip(&truth_depth)
                .map(|(&s, &d)| if d > 0.0 && s.is_finite() { (s - d).abs() / d } else { f32::NAN })
                .collect();
            let p = self.out.join(format!("depth_error_{k}.png"));
            save_colormap(&p, w, h, &err, 0.0, 0.05)?;
            self.written.push(p);
        }
        Ok(())
    }

    pub fn labelled(&mut self, msg: PointCloud2) -> Result<()> {
        if let Some(g) = &mut self.ground {
            g.add_labelled(&msg)?;
        }
        if let Some(k) = self.pick(&msg.header) {
            self.labelled[k] = Some(msg);
        }
        Ok(())
    }

    pub fn plane(&mut self, msg: &ModelCoefficients) -> Result<()> {
        match &mut self.ground {
            Some(g) => g.add_plane(msg),
            None => Ok(()),
        }
    }

    pub fn left(&mut self, msg: &Image) -> Result<()> {
        let Some(k) = self.pick(&msg.header) else { return Ok(()) };
        let img = rgb_from_msg(msg)?;
        self.save_png(&img, format!("left_rect_{k}.png"))?;
        self.left[k] = Some(img);
        Ok(())
    }

    pub fn overlay(&mut self, msg: &Image) -> Result<()> {
        let t = bag_time(&msg.header);
        let Some(k) = self.overlay_picks.iter().position(|&p| p == t) else { return Ok(()) };
        self.save_png(&rgb_from_msg(msg)?, format!("terrain_labels_{k}.png"))
    }

    /// The height-label overlays of the picks, and the accuracy figures (with a truth).
    pub fn finish(mut self) -> Result<(Vec<PathBuf>, Option<DepthReport>, Option<GroundReport>)> {
        for k in 0..self.picks.len() {
            if let (Some(img), Some(cloud), Some(intr)) = (&self.left[k], &self.labelled[k], self.intrinsics) {
                let overlay = label_overlay(img, cloud, intr)?;
                self.save_png(&overlay, format!("stereo_labels_{k}.png"))?;
            }
        }
        Ok((self.written, self.depth.map(|d| d.report()), self.ground.map(|g| g.report())))
    }
}

/// Feeds `ev` from a recording that has the clouds and images (a graph whose stereo stage is
/// not terrain_nav's, which the offline pass cannot make again).
pub fn from_recording(recorded: &Path, ev: &mut Evidence) -> Result<()> {
    for m in BagReader::open(recorded)? {
        let m = m?;
        let what = || format!("recorded {}", m.topic);
        match m.topic.as_str() {
            POINTS => ev.cloud(&decode(&m.data).with_context(what)?),
            LABELLED => ev.labelled(decode(&m.data).with_context(what)?),
            PLANE => ev.plane(&decode(&m.data).with_context(what)?),
            LEFT => ev.left(&decode(&m.data).with_context(what)?),
            OVERLAY => ev.overlay(&decode(&m.data).with_context(what)?),
            _ => Ok(()),
        }
        .with_context(what)?;
    }
    Ok(())
}

/// Feeds `ev` from the one process's stages run on `bag` without a roscore
/// (`terrain_nav run --bag`'s pipeline), with the model, backbone and goal the ROS pass had;
/// every frame is labelled there, so it takes about as long as the bag plays. Shows its progress.
pub fn offline_pass(
    bag: &Path,
    model: Option<&Path>,
    backbone: &str,
    goal: Option<(f64, f64)>,
    ev: &mut Evidence,
) -> Result<()> {
    let mut classifier = vec![("backbone", ParamValue::Str(backbone.into()))];
    classifier.extend(model.map(|m| ("model_path", ParamValue::Str(m.display().to_string()))));
    let params = PipelineParams::with_classifier(&classifier).map_err(anyhow::Error::msg)?;
    let opts = OfflineOptions { bag, camera: "/stereo", goal, seconds: None };
    let mut failed: Option<anyhow::Error> = None;
    let mut shown = -1.0;
    run_bag(&opts, params, |bus, bag_s| {
        if failed.is_some() {
            return;
        }
        if bag_s - shown >= 5.0 {
            eprintln!("offline pass: {bag_s:.0} s of the bag");
            shown = bag_s;
        }
        let fed = (|| -> Result<()> {
            for c in bus.drain_published::<PointCloud2>(POINTS) {
                ev.cloud(&c)?;
            }
            for c in bus.drain_published::<PointCloud2>(LABELLED) {
                ev.labelled(c)?;
            }
            for p in bus.drain_published::<ModelCoefficients>(PLANE) {
                ev.plane(&p)?;
            }
            for i in bus.drain_published::<Image>(LEFT) {
                ev.left(&i)?;
            }
            for i in bus.drain_published::<Image>(OVERLAY) {
                ev.overlay(&i)?;
            }
            Ok(())
        })();
        failed = fed.err();
    })
    .map_err(anyhow::Error::msg)
    .with_context(|| format!("the offline pass on {}", bag.display()))?;
    failed.map_or(Ok(()), Err)
}
