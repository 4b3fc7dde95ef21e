//! Measured agreement between what the graph produced and the simulator's truth.

use anyhow::{Context, Result};
use std::path::Path;
use terrain_bag::{BagReader, Time};
use terrain_ros::convert::{cloud_from_msg, decode};
use terrain_ros::msgs::sensor_msgs::PointCloud2;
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
pub fn depth_error(recorded: &Path, topic: &str, truth: &TruthSet, classes: &[u8], max_depth_m: f32) -> Result<DepthReport> {
    let mut hist = vec![0u64; BINS + 1];
    let (mut clouds, mut matched, mut considered, mut covered) = (0, 0, 0u64, 0u64);
    let (w, h) = (truth.width as usize, truth.height as usize);
    for m in BagReader::open(recorded)? {
        let m = m?;
        if m.topic != topic {
            continue;
        }
        clouds += 1;
        let msg: PointCloud2 = decode(&m.data).context("decoding a recorded PointCloud2")?;
        let stamp = Time { sec: msg.header.stamp.sec, nsec: msg.header.stamp.nsec };
        let Some(frame) = truth.frame_at(stamp) else { continue };
        let cloud = cloud_from_msg(&msg)?;
        let (Some(pixels), Some((cw, ch))) = (&cloud.pixel, cloud.organized) else {
            anyhow::bail!("{topic} is not an organized cloud; cannot compare per pixel");
        };
        anyhow::ensure!((cw as usize, ch as usize) == (w, h), "cloud is {cw}x{ch}, truth {w}x{h}");
        matched += 1;
        let depth = truth.depth_m(frame)?;
        let class = truth.class(frame)?;
        let mut stereo = vec![f32::NAN; w * h];
        for (p, &(u, v)) in cloud.points.iter().zip(pixels) {
            stereo[v as usize * w + u as usize] = p.z;
        }
        for k in 0..w * h {
            let d = depth[k];
            if d <= 0.0 || d > max_depth_m || !classes.contains(&class[k]) {
                continue;
            }
            considered += 1;
            if stereo[k].is_finite() {
                covered += 1;
                let e = ((stereo[k] - d).abs() / d) as f64;
                hist[((e * BINS as f64) as usize).min(BINS)] += 1;
            }
        }
    }
    let gross: u64 = hist[(BINS / 10)..].iter().sum();
    Ok(DepthReport {
        clouds,
        matched_frames: matched,
        truth_pixels: considered,
        coverage: covered as f64 / considered.max(1) as f64,
        median_rel_error: percentile(&hist, covered, 0.5),
        p90_rel_error: percentile(&hist, covered, 0.9),
        gross_fraction: gross as f64 / covered.max(1) as f64,
    })
}
