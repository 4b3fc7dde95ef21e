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
    pub fn compute(z: Vec<f32>, organized: Option<(u32, u32)>, max_depth_m: f32) -> Option<CloudStats> {
        // Positive floats order as their bit patterns do: the selection works on integers.
        let z: Vec<u32> = z.into_iter().filter(|&z| z > 0.0 && z <= max_depth_m).map(f32::to_bits).collect();
        if z.is_empty() {
            return None;
        }
        let n = z.len();
        let rank = |q: f64| ((n - 1) as f64 * q).round() as usize;
        let [p05, median, p95] = order_statistics(&z, [rank(0.05), rank(0.5), rank(0.95)]).map(f32::from_bits);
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

/// The values at ascending `ranks` (0-based) of `values` in sorted order, without sorting or
/// reordering them: one pass counts the values by their top 16 bits, the counts tell which
/// bucket each rank falls in, and a second pass gathers just those buckets' values to select
/// in. On 200 000 depths, a frame's worth, [`CloudStats::compute`] takes two thirds of the
/// time it took selecting three times in place.
fn order_statistics<const K: usize>(values: &[u32], ranks: [usize; K]) -> [u32; K] {
    const SHIFT: u32 = 16;
    assert!(K < u8::MAX as usize);
    debug_assert!(ranks.is_sorted() && ranks.last().is_none_or(|&r| r < values.len()));
    let mut count = vec![0u32; 1 << (32 - SHIFT)];
    for &v in values {
        count[(v >> SHIFT) as usize] += 1;
    }
    // Each rank's bucket, and its rank among that bucket's values.
    let (mut bucket, mut within) = ([0u32; K], [0usize; K]);
    let (mut below, mut k) = (0usize, 0);
    for (b, &c) in count.iter().enumerate() {
        while k < K && ranks[k] < below + c as usize {
            (bucket[k], within[k]) = (b as u32, ranks[k] - below);
            k += 1;
        }
        below += c as usize;
        if k == K {
            break;
        }
    }
    // Per bucket, 1 + the first rank in it (0: no rank there); a rank sharing its bucket with
    // an earlier one selects among the earlier one's values.
    let mut slot = vec![0u8; count.len()];
    for k in (0..K).rev() {
        slot[bucket[k] as usize] = k as u8 + 1;
    }
    let mut gathered: [Vec<u32>; K] = std::array::from_fn(|_| Vec::new());
    for &v in values {
        if let Some(k) = (slot[(v >> SHIFT) as usize] as usize).checked_sub(1) {
            gathered[k].push(v);
        }
    }
    std::array::from_fn(|k| {
        let first = slot[bucket[k] as usize] as usize - 1;
        *gathered[first].select_nth_unstable(within[k]).1
    })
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
            // Close depths (many to a bucket of the selection) and depths spread over powers of
            // two from a millimetre to 80 m (a bucket each), as bands of one cloud.
            let close = (0..n).map(|k| 0.5 + ((k * 7919) % 613) as f32 * 0.01);
            let spread = (0..n / 3).map(|k| 0.001 * 2f32.powf(((k * 104729) % 1000) as f32 * 0.0163));
            for zs in [close.clone().collect::<Vec<f32>>(), close.chain(spread).collect()] {
                let s = CloudStats::compute(zs.clone(), None, 100.0).unwrap();
                let mut sorted = zs.clone();
                sorted.sort_unstable_by(f32::total_cmp);
                let pct = |q: f64| sorted[((zs.len() - 1) as f64 * q).round() as usize] as f64;
                assert_eq!(
                    (s.depth_p05_m, s.depth_median_m, s.depth_p95_m),
                    (pct(0.05), pct(0.5), pct(0.95)),
                    "n = {n}"
                );
            }
        }
    }
}
