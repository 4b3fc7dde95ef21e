//! How healthy a stereo cloud is: how much of the image got a depth, and how far it reaches.
//! The stereo monitor node reports this so an operator sees at once when stereo is blind
//! (lens cap, textureless ground, wrong calibration) instead of finding out from the cost map.

#[derive(Debug, Clone, PartialEq)]
pub struct CloudStats {
    /// Finite points within range.
    pub points: usize,
    /// `points` over the organized cloud's width x height; `None` for unorganized clouds.
    pub valid_fraction: Option<f64>,
    /// 5th, 50th and 95th percentile of the optical-axis depth z [m] of those points.
    pub depth_p05_m: f64,
    pub depth_median_m: f64,
    pub depth_p95_m: f64,
}

/// Verdict on one cloud, against the operator's thresholds.
#[derive(Debug, Clone, PartialEq)]
pub enum StereoHealth {
    Ok,
    /// Too little of the image has depth.
    Sparse {
        valid_fraction: f64,
        min_valid_fraction: f64,
    },
    /// Nothing usable at all.
    Empty,
}

impl CloudStats {
    /// Statistics over the points with 0 < z ≤ `max_depth_m`, of a cloud given as its finite
    /// points' depths `z_m` and its organized width × height (if it has one); `None` when
    /// there are none.
    pub fn compute(mut z: Vec<f32>, organized: Option<(u32, u32)>, max_depth_m: f32) -> Option<CloudStats> {
        z.retain(|&z| z > 0.0 && z <= max_depth_m);
        if z.is_empty() {
            return None;
        }
        // Three order statistics by selection, not a sort of every depth (linear, not n log n,
        // on ~200 000 points a frame): the median first, then each tail within its side.
        let n = z.len();
        let rank = |q: f64| ((n - 1) as f64 * q).round() as usize;
        let (r05, r50, r95) = (rank(0.05), rank(0.5), rank(0.95));
        let (below, median, above) = z.select_nth_unstable_by(r50, f32::total_cmp);
        let median = *median;
        let p05 = if r05 < r50 { *below.select_nth_unstable_by(r05, f32::total_cmp).1 } else { median };
        let p95 = if r95 > r50 { *above.select_nth_unstable_by(r95 - r50 - 1, f32::total_cmp).1 } else { median };
        Some(CloudStats {
            points: n,
            valid_fraction: organized.map(|(w, h)| n as f64 / (w as f64 * h as f64)),
            depth_p05_m: p05 as f64,
            depth_median_m: median as f64,
            depth_p95_m: p95 as f64,
        })
    }

    pub fn health(stats: Option<&CloudStats>, min_valid_fraction: f64) -> StereoHealth {
        match stats {
            None => StereoHealth::Empty,
            Some(CloudStats { valid_fraction: Some(f), .. }) if *f < min_valid_fraction => {
                StereoHealth::Sparse { valid_fraction: *f, min_valid_fraction }
            }
            Some(_) => StereoHealth::Ok,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_fraction() {
        let zs: Vec<f32> = (1..=100).map(|i| i as f32 * 0.1).collect(); // 0.1 .. 10 m
        let s = CloudStats::compute(zs, Some((20, 10)), 5.0).unwrap();
        assert_eq!(s.points, 50);
        assert_eq!(s.valid_fraction, Some(0.25));
        assert!((s.depth_median_m - 2.55).abs() < 0.051, "{s:?}"); // nearest rank of 50 values
        assert!((s.depth_p05_m - 0.3).abs() < 0.051 && (s.depth_p95_m - 4.8).abs() < 0.051, "{s:?}");
        assert_eq!(CloudStats::health(Some(&s), 0.2), StereoHealth::Ok);
        assert_eq!(
            CloudStats::health(Some(&s), 0.3),
            StereoHealth::Sparse { valid_fraction: 0.25, min_valid_fraction: 0.3 }
        );
    }

    #[test]
    fn nothing_in_range_is_empty() {
        assert_eq!(CloudStats::compute(vec![20.0, -1.0], None, 15.0), None);
        assert_eq!(CloudStats::health(None, 0.2), StereoHealth::Empty);
    }

    #[test]
    fn percentiles_are_the_sorted_depths_order_statistics() {
        for n in [1usize, 2, 3, 19, 20, 21, 1000, 4097] {
            // A scrambled but deterministic set of depths, with repeats.
            let zs: Vec<f32> = (0..n).map(|k| 0.5 + ((k * 7919) % 613) as f32 * 0.01).collect();
            let s = CloudStats::compute(zs.clone(), None, 100.0).unwrap();
            let mut sorted = zs.clone();
            sorted.sort_unstable_by(f32::total_cmp);
            let pct = |q: f64| sorted[((n - 1) as f64 * q).round() as usize] as f64;
            assert_eq!((s.depth_p05_m, s.depth_median_m, s.depth_p95_m), (pct(0.05), pct(0.5), pct(0.95)), "n = {n}");
        }
    }
}
