//! Measured agreement between what the graph produced and the simulator's truth.

use crate::stamp::bag_time;
use anyhow::{Context, Result};
use std::path::Path;
use terrain_bag::BagReader;
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::pcl_msgs::ModelCoefficients;
use terrain_ros::msgs::sensor_msgs::PointCloud2;
use terrain_sim::scene::Class;
use terrain_sim::truth::TruthSet;

/// Relative depth error histogram resolution: bins of 1e-4 up to 100 %.
const BINS: usize = 10_000;

#[derive(Debug, Clone, serde::Serialize)]
pub struct DepthReport {
    /// Clouds in the recording, and how many matched a truth frame by stamp.
    pub clouds: usize,
    pub matched_frames: usize,
    /// Truth pixels considered (right class, depth within range), summed over frames.
    pub truth_pixels: u64,
    /// Of those, how many got a stereo depth.
    pub coverage: f64,
    /// Median and 90th percentile of |z_stereo − z_truth| / z_truth over covered pixels.
    pub median_rel_error: f64,
    pub p90_rel_error: f64,
    /// Fraction of covered pixels off by more than 10 % (gross mismatches).
    pub gross_fraction: f64,
}

fn percentile(hist: &[u64], total: u64, q: f64) -> f64 {
    let target = (total as f64 * q).ceil() as u64;
    let mut acc = 0;
    for (i, &n) in hist.iter().enumerate() {
        acc += n;
        if acc >= target.max(1) {
            return (i as f64 + 0.5) / BINS as f64;
        }
    }
    1.0
}

/// Compares every `topic` cloud in `recorded` to the truth depth of the frame with its stamp,
/// on pixels whose truth class is in `classes` and depth is in (0, `max_depth_m`].
pub fn depth_error(
    recorded: &Path,
    topic: &str,
    truth: &TruthSet,
    classes: &[u8],
    max_depth_m: f32,
) -> Result<DepthReport> {
    let mut acc = DepthError::new(truth, classes, max_depth_m);
    for m in BagReader::open(recorded)? {
        let m = m?;
        if m.topic == topic {
            acc.add(&decode(&m.data).context("decoding a recorded PointCloud2")?)
                .with_context(|| format!("{topic} cannot be compared per pixel"))?;
        }
    }
    Ok(acc.report())
}

/// [`depth_error`] one cloud at a time, for clouds that never touch a disk (the main job's
/// offline pass).
pub struct DepthError<'t> {
    truth: &'t TruthSet,
    classes: Vec<u8>,
    max_depth_m: f32,
    hist: Vec<u64>,
    clouds: usize,
    matched: usize,
    considered: u64,
    covered: u64,
}

impl<'t> DepthError<'t> {
    pub fn new(truth: &'t TruthSet, classes: &[u8], max_depth_m: f32) -> Self {
        DepthError {
            truth,
            classes: classes.to_vec(),
            max_depth_m,
            hist: vec![0; BINS + 1],
            clouds: 0,
            matched: 0,
            considered: 0,
            covered: 0,
        }
    }

    pub fn add(&mut self, msg: &PointCloud2) -> Result<()> {
        let truth = self.truth;
        let (w, h) = (truth.width as usize, truth.height as usize);
        self.clouds += 1;
        let Some(frame) = truth.frame_at(bag_time(&msg.header)) else { return Ok(()) };
        let (cw, ch, stereo) = crate::snapshots::depth_image(msg)?;
        anyhow::ensure!((cw as usize, ch as usize) == (w, h), "cloud is {cw}x{ch}, truth {w}x{h}");
        self.matched += 1;
        let depth = truth.depth_m(frame)?;
        let class = truth.class(frame)?;
        for k in 0..w * h {
            let d = depth[k];
            if d <= 0.0 || d > self.max_depth_m || !self.classes.contains(&class[k]) {
                continue;
            }
            self.considered += 1;
            if stereo[k].is_finite() {
                self.covered += 1;
                let e = ((stereo[k] - d).abs() / d) as f64;
                self.hist[((e * BINS as f64) as usize).min(BINS)] += 1;
            }
        }
        Ok(())
    }

    pub fn report(&self) -> DepthReport {
        let gross: u64 = self.hist[(BINS / 10)..].iter().sum();
        DepthReport {
            clouds: self.clouds,
            matched_frames: self.matched,
            truth_pixels: self.considered,
            coverage: self.covered as f64 / self.considered.max(1) as f64,
            median_rel_error: percentile(&self.hist, self.covered, 0.5),
            p90_rel_error: percentile(&self.hist, self.covered, 0.9),
            gross_fraction: gross as f64 / self.covered.max(1) as f64,
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct GroundReport {
    /// Planes in the recording matched to a truth frame.
    pub frames: usize,
    /// Angle between fitted and true ground normals [deg].
    pub median_normal_error_deg: f64,
    pub max_normal_error_deg: f64,
    /// |fitted − true| camera height above the ground [m].
    pub max_height_error_m: f64,
    /// Labelled points whose truth surface is over `obstacle_truth_m` high (and within range):
    /// how many, and the fraction labelled obstacle.
    pub obstacle_points: u64,
    pub obstacle_recall: f64,
    /// Labelled points on bare textured ground (truth height < 1 cm): how many, and the
    /// fraction labelled traversable.
    pub ground_points: u64,
    pub ground_traversable: f64,
}

/// Compares the stereo ground node's planes and labelled clouds with the truth: labelled points
/// are projected into the left image to look up the truth of their pixel.
pub fn ground_error(
    recorded: &Path,
    plane_topic: &str,
    labelled_topic: &str,
    truth: &TruthSet,
    obstacle_truth_m: f32,
    max_range_m: f32,
) -> Result<GroundReport> {
    let mut acc = GroundError::new(truth, obstacle_truth_m, max_range_m);
    for m in BagReader::open(recorded)? {
        let m = m?;
        if m.topic == plane_topic {
            acc.add_plane(&decode(&m.data)?)?;
        } else if m.topic == labelled_topic {
            acc.add_labelled(&decode(&m.data)?)?;
        }
    }
    Ok(acc.report())
}

/// [`ground_error`] one plane and labelled cloud at a time.
pub struct GroundError<'t> {
    truth: &'t TruthSet,
    obstacle_truth_m: f32,
    max_range_m: f32,
    normal_err_deg: Vec<f64>,
    height_err_m: f64,
    obstacles: u64,
    obstacles_hit: u64,
    ground: u64,
    ground_ok: u64,
}

impl<'t> GroundError<'t> {
    pub fn new(truth: &'t TruthSet, obstacle_truth_m: f32, max_range_m: f32) -> Self {
        GroundError {
            truth,
            obstacle_truth_m,
            max_range_m,
            normal_err_deg: Vec::new(),
            height_err_m: 0.0,
            obstacles: 0,
            obstacles_hit: 0,
            ground: 0,
            ground_ok: 0,
        }
    }

    pub fn add_plane(&mut self, c: &ModelCoefficients) -> Result<()> {
        let Some(frame) = self.truth.frame_at(bag_time(&c.header)) else { return Ok(()) };
        anyhow::ensure!(c.values.len() == 4, "plane with {} coefficients", c.values.len());
        let (n_true, h_true) = self.truth.ground_in_camera(frame)?;
        let n = nalgebra::Vector3::new(c.values[0] as f64, c.values[1] as f64, c.values[2] as f64);
        self.normal_err_deg.push(n.normalize().dot(&n_true).clamp(-1.0, 1.0).acos().to_degrees());
        self.height_err_m = self.height_err_m.max((c.values[3] as f64 - h_true).abs());
        Ok(())
    }

    pub fn add_labelled(&mut self, msg: &PointCloud2) -> Result<()> {
        let truth = self.truth;
        let Some(frame) = truth.frame_at(bag_time(&msg.header)) else { return Ok(()) };
        let (w, h) = (truth.width as usize, truth.height as usize);
        let (class, theight) = (truth.class(frame)?, truth.height_m(frame)?);
        let bare = [Class::Gravel as u8, Class::ShortGrass as u8, Class::Mud as u8];
        for (k, obstacle) in crate::snapshots::labelled_pixels(msg, truth.intrinsics(), w, h, self.max_range_m as f64)?
        {
            if theight[k] > self.obstacle_truth_m {
                self.obstacles += 1;
                self.obstacles_hit += obstacle as u64;
            } else if theight[k] < 0.01 && bare.contains(&class[k]) {
                self.ground += 1;
                self.ground_ok += (!obstacle) as u64;
            }
        }
        Ok(())
    }

    pub fn report(&self) -> GroundReport {
        let mut normal_err = self.normal_err_deg.clone();
        normal_err.sort_by(f64::total_cmp);
        GroundReport {
            frames: normal_err.len(),
            median_normal_error_deg: normal_err.get(normal_err.len() / 2).copied().unwrap_or(f64::NAN),
            max_normal_error_deg: normal_err.last().copied().unwrap_or(f64::NAN),
            max_height_error_m: self.height_err_m,
            obstacle_points: self.obstacles,
            obstacle_recall: self.obstacles_hit as f64 / self.obstacles.max(1) as f64,
            ground_points: self.ground,
            ground_traversable: self.ground_ok as f64 / self.ground.max(1) as f64,
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct LabelReport {
    /// Label images in the recording matched to a truth frame.
    pub frames: usize,
    /// IoU over ground-surface pixels: drivable (gravel, short and tall grass) and mud.
    pub drivable_iou: f64,
    pub mud_iou: f64,
}

/// IoU of the classifier's labels (1 drivable, 2 obstacle) against the truth over the ground
/// surfaces the classifier is for (gravel, short and tall grass: drivable; mud: not), summed
/// over the images added. Raised objects are stereo's and not counted.
#[derive(Debug, Clone, Default)]
pub struct SurfaceIou {
    inter: [u64; 2],
    union: [u64; 2],
}

impl SurfaceIou {
    pub fn of(labels: &[u8], class: &[u8]) -> Self {
        let mut s = SurfaceIou::default();
        s.add(labels, class);
        s
    }

    /// Adds one label image and its truth class image (same size).
    pub fn add(&mut self, labels: &[u8], class: &[u8]) {
        const SURFACES: [Class; 4] = [Class::Gravel, Class::ShortGrass, Class::TallGrass, Class::Mud];
        for (&label, &c) in labels.iter().zip(class) {
            if !SURFACES.iter().any(|s| *s as u8 == c) {
                continue;
            }
            let t = if c == Class::Mud as u8 { 2 } else { 1 };
            for (i, cls) in [1u8, 2].into_iter().enumerate() {
                let (a, b) = (t == cls, label == cls);
                self.inter[i] += (a && b) as u64;
                self.union[i] += (a || b) as u64;
            }
        }
    }

    pub fn drivable(&self) -> f64 {
        self.inter[0] as f64 / self.union[0].max(1) as f64
    }

    pub fn mud(&self) -> f64 {
        self.inter[1] as f64 / self.union[1].max(1) as f64
    }
}

/// Compares the classifier's `mono8` label images (1 drivable, 2 obstacle) with the truth, over
/// the ground surfaces the classifier is for; raised objects are stereo's.
pub fn label_error(recorded: &Path, topic: &str, truth: &TruthSet) -> Result<LabelReport> {
    use terrain_ros::msgs::sensor_msgs::Image;
    let (mut frames, mut iou) = (0, SurfaceIou::default());
    for m in BagReader::open(recorded)? {
        let m = m?;
        if m.topic != topic {
            continue;
        }
        let img: Image = decode(&m.data)?;
        let Some(frame) = truth.frame_at(bag_time(&img.header)) else { continue };
        anyhow::ensure!(
            img.encoding == "mono8" && img.data.len() == (truth.width * truth.height) as usize,
            "label image {}x{} {}",
            img.width,
            img.height,
            img.encoding
        );
        frames += 1;
        iou.add(&img.data, &truth.class(frame)?);
    }
    Ok(LabelReport { frames, drivable_iou: iou.drivable(), mud_iou: iou.mud() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surface_iou_counts_ground_surfaces_only() {
        let (g, m, r) = (Class::Gravel as u8, Class::Mud as u8, Class::Rock as u8);
        // Truth: gravel, gravel, mud, mud, rock. Labels: right, wrong, right, wrong, (ignored).
        let s = SurfaceIou::of(&[1, 2, 2, 1, 2], &[g, g, m, m, r]);
        // Drivable: truth {0,1}, labelled {0,3}: 1 of 3. Mud: truth {2,3}, labelled {1,2}: 1 of 3.
        assert!((s.drivable() - 1.0 / 3.0).abs() < 1e-12 && (s.mud() - 1.0 / 3.0).abs() < 1e-12);
        let mut sum = s.clone();
        sum.add(&[1, 2], &[g, m]);
        assert!((sum.drivable() - 0.5).abs() < 1e-12 && (sum.mud() - 0.5).abs() < 1e-12);
        assert_eq!(SurfaceIou::default().drivable(), 0.0, "nothing seen: 0, not NaN");
    }
}
