//! The road plane by the v-disparity method of stereo obstacle detection (Labayrade, Aubert
//! and Tarel, 2002): a histogram of disparities per image row, in which a flat road seen by a
//! camera without roll is the line d = a·v + b; the line with most pixels on it gives the
//! camera's pitch and height. The field's standard answer, kept as the peer the Hough plane is
//! measured against on real pairs (`terrain_nav geometry`); it cannot see roll.

use crate::ground::GroundPlane;
use nalgebra::Vector3;
use terrain_core::StereoCamera;

/// The road line in the v-disparity image: d = `a`·v + `b` [px of disparity, v in rows], and the
/// pixels within a disparity of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadLine {
    pub a: f64,
    pub b: f64,
    pub support: u32,
}

/// The v-disparity image: `counts[v * bins + d]` pixels of row v with disparity in [d, d + 1).
fn histogram(disparity: &[f32], width: usize, height: usize, bins: usize) -> Vec<u32> {
    let mut counts = vec![0u32; height * bins];
    for (v, row) in disparity.chunks_exact(width).enumerate().take(height) {
        for &d in row {
            if d.is_finite() && d > 0.0 && (d as usize) < bins {
                counts[v * bins + d as usize] += 1;
            }
        }
    }
    counts
}

/// Pixels within one disparity of the line, over the rows below `horizon_row` (where it is
/// positive).
fn support(counts: &[u32], bins: usize, a: f64, b: f64) -> u32 {
    let rows = counts.len() / bins;
    (0..rows)
        .map(|v| {
            let d = a * v as f64 + b;
            if d < 1.0 || d >= bins as f64 - 1.0 {
                return 0;
            }
            let k = d as usize;
            counts[v * bins + k - 1] + counts[v * bins + k] + counts[v * bins + k + 1]
        })
        .sum()
}

/// The road line of a disparity image (`width` × `height`, NaN where none): every line through
/// two rows' most common disparities is tried (Labayrade's Hough, over the candidates that can
/// win), with a slope in `slope` (a road's: B·cos θ / h for the heights and pitches the mount
/// allows; walls and trees are lines of no slope, and outvote the road without this), the one
/// with the most pixels on it kept, then fitted by least squares to the pixels near it.
pub fn road_line(disparity: &[f32], width: usize, height: usize, slope: (f64, f64)) -> Option<RoadLine> {
    let bins = disparity.iter().filter(|d| d.is_finite()).fold(0.0f32, |m, &d| m.max(d)).ceil() as usize + 2;
    if bins < 4 || height < 4 {
        return None;
    }
    let counts = histogram(disparity, width, height, bins);
    // Each row's most common disparity, where the row has enough pixels to say.
    let peaks: Vec<(usize, usize)> = (0..height)
        .filter_map(|v| {
            let row = &counts[v * bins..(v + 1) * bins];
            let (d, &n) = row.iter().enumerate().skip(1).max_by_key(|(_, &n)| n)?;
            (n as usize * 50 >= width).then_some((v, d))
        })
        .collect();
    let mut best: Option<RoadLine> = None;
    // Pairs of rows at least a tenth of the image apart; every fourth peak is dense enough.
    let sampled: Vec<&(usize, usize)> = peaks.iter().step_by(2).collect();
    for (i, &&(v1, d1)) in sampled.iter().enumerate() {
        for &&(v2, d2) in &sampled[i + 1..] {
            if v2 - v1 < height / 10 || d2 <= d1 {
                continue;
            }
            let a = (d2 as f64 - d1 as f64) / (v2 as f64 - v1 as f64);
            if a < slope.0 || a > slope.1 {
                continue;
            }
            let b = d1 as f64 + 0.5 - a * v1 as f64;
            let s = support(&counts, bins, a, b);
            if best.is_none_or(|l| s > l.support) {
                best = Some(RoadLine { a, b, support: s });
            }
        }
    }
    let line = best?;
    // Least squares on the pixels within a disparity of the line.
    let (mut sw, mut sv, mut sd, mut svv, mut svd) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (v, row) in disparity.chunks_exact(width).enumerate() {
        let want = line.a * v as f64 + line.b;
        for &d in row.iter().filter(|d| d.is_finite() && (**d as f64 - want).abs() <= 1.0) {
            let (v, d) = (v as f64, d as f64);
            sw += 1.0;
            sv += v;
            sd += d;
            svv += v * v;
            svd += v * d;
        }
    }
    let det = sw * svv - sv * sv;
    if sw < 10.0 || det.abs() < 1e-9 {
        return Some(line);
    }
    let a = (sw * svd - sv * sd) / det;
    Some(RoadLine { a, b: (sd - a * sv) / sw, support: line.support })
}

/// The ground plane a road line means for `camera` (the disparity image's own camera): with
/// pitch θ down and height h, a level road has d = (B/h)·(cos θ·(v − c_y) + f_y·sin θ), so
/// tan θ = (b + a·c_y) / (a·f_y) and h = B·cos θ / a. No roll.
pub fn plane_of(line: &RoadLine, camera: &StereoCamera) -> Option<GroundPlane> {
    // (The slope a road of height h has in pixels of this camera: `camera.baseline_m / h`.)
    let c = &camera.left;
    if line.a <= 0.0 {
        return None;
    }
    let theta = ((line.b + line.a * c.cy) / (line.a * c.fy)).atan();
    let height_m = camera.baseline_m * theta.cos() / line.a;
    Some(GroundPlane {
        normal: Vector3::new(0.0, -theta.cos(), -theta.sin()),
        height_m,
        inliers: line.support,
        points: 0,
        used_prior: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_core::PinholeCamera;

    #[test]
    fn a_level_road_gives_back_the_pitch_and_height() {
        // A road 1.4 m under a camera pitched 4° down, the sky and a wall above: the disparity
        // each row of road has, and a fronto-parallel wall at 8 m over the upper rows.
        let camera = StereoCamera {
            left: PinholeCamera { width: 200, height: 150, fx: 180.0, fy: 180.0, cx: 99.5, cy: 74.5 },
            baseline_m: 0.5,
        };
        let (theta, h) = (4f64.to_radians(), 1.4);
        let c = &camera.left;
        let mut d = vec![f32::NAN; 200 * 150];
        for v in 0..150 {
            let road = camera.baseline_m / h * (theta.cos() * (v as f64 - c.cy) + c.fy * theta.sin());
            for u in 0..200 {
                d[v * 200 + u] = if u < 60 && v < 90 {
                    (c.fx * camera.baseline_m / 8.0) as f32
                } else if road > 0.5 {
                    road as f32
                } else {
                    f32::NAN
                };
            }
        }
        // The mount's height within a factor of two either way.
        let a = camera.baseline_m / h;
        let line = road_line(&d, 200, 150, (a / 2.0, 2.0 * a)).unwrap();
        let plane = plane_of(&line, &camera).unwrap();
        let truth = Vector3::new(0.0, -theta.cos(), -theta.sin());
        assert!(plane.normal.dot(&truth).acos().to_degrees() < 0.05, "{plane:?}");
        assert!((plane.height_m - h).abs() < 0.01, "{plane:?}");
    }
}
