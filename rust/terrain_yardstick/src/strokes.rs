//! Human-like strokes from a truth mask: the eval-kit's `make_strokes.py` protocol, ported.
//! A person paints 3–8 short thick strokes per class (round brush, radius 4 px) well inside
//! each region: the region is first eroded by brush radius + margin (Euclidean distance, the
//! image and ROI borders counting as boundaries), so a stroke never touches another class;
//! starts are spread out (the best of 40 random candidates, farthest from this class's earlier
//! strokes); each stroke walks along its region, turning where it meets the eroded edge; an
//! over-long stroke is trimmed to stay within the budget. The same algorithm and parameters as
//! the eval-kit; the random stream is the project's own, so a seed gives other strokes than
//! numpy's — `terrain_nav yardstick --eval-kit DIR` runs the eval-kit's script itself.

use terrain_core::rng::Rng;

/// The eval-kit's share of a budget for the drivable class (`make_strokes.py --split`).
pub const DEFAULT_SPLIT: f64 = 0.5;

/// The eval-kit's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrokeParams {
    pub radius: usize,
    pub margin: usize,
    pub min_strokes: usize,
    pub max_strokes: usize,
    pub candidates: usize,
    pub max_extra: usize,
    /// Share of the budget for the drivable class.
    pub split: f64,
}

impl Default for StrokeParams {
    fn default() -> Self {
        StrokeParams {
            radius: 4,
            margin: 3,
            min_strokes: 3,
            max_strokes: 8,
            candidates: 40,
            max_extra: 8,
            split: DEFAULT_SPLIT,
        }
    }
}

/// A region of interest as fractions of the frame (x0, x1, y0, y1), half-open, rounded to
/// pixels as Python rounds (half to even).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roi {
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
}

impl Roi {
    pub const LEFT_HALF: Roi = Roi { x0: 0.0, x1: 0.5, y0: 0.0, y1: 1.0 };
    pub const RIGHT_HALF: Roi = Roi { x0: 0.5, x1: 1.0, y0: 0.0, y1: 1.0 };

    /// Whether pixel (x, y) of a `width` × `height` frame is inside.
    pub fn contains(&self, x: usize, y: usize, width: usize, height: usize) -> bool {
        let px = |f: f64, n: usize| (f * n as f64).round_ties_even().max(0.0) as usize;
        (px(self.x0, width)..px(self.x1, width)).contains(&x) && (px(self.y0, height)..px(self.y1, height)).contains(&y)
    }

    /// The eval-kit's `--roi` argument.
    pub fn arg(&self) -> String {
        format!("{},{},{},{}", self.x0, self.x1, self.y0, self.y1)
    }
}

/// Exact Euclidean distance of every region pixel to the nearest pixel outside it (outside the
/// frame counts as outside), by Felzenszwalb & Huttenlocher's two 1-D passes.
fn distance_inside(region: &[bool], width: usize, height: usize) -> Vec<f64> {
    const INF: f64 = 1e20;
    // Padded by one pixel of "outside" all round, as the eval-kit pads before its transform.
    let (w, h) = (width + 2, height + 2);
    let mut f = vec![0.0f64; w * h];
    for y in 0..height {
        for x in 0..width {
            if region[y * width + x] {
                f[(y + 1) * w + x + 1] = INF;
            }
        }
    }
    let pass = |line: &mut [f64]| {
        let n = line.len();
        let (mut v, mut z) = (vec![0usize; n], vec![0.0f64; n + 1]);
        let mut k = 0;
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        for q in 1..n {
            loop {
                let p = v[k];
                let s = ((line[q] + (q * q) as f64) - (line[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
                if s <= z[k] && k > 0 {
                    k -= 1;
                    continue;
                }
                if s <= z[k] {
                    // k == 0 and the new parabola is lower everywhere.
                    v[0] = q;
                    z[1] = f64::INFINITY;
                    break;
                }
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
        let mut out = vec![0.0f64; n];
        k = 0;
        for (q, o) in out.iter_mut().enumerate() {
            while z[k + 1] < q as f64 {
                k += 1;
            }
            let p = v[k];
            *o = (q as f64 - p as f64).powi(2) + line[p];
        }
        line.copy_from_slice(&out);
    };
    let mut col = vec![0.0f64; h];
    for x in 0..w {
        (0..h).for_each(|y| col[y] = f[y * w + x]);
        pass(&mut col);
        (0..h).for_each(|y| f[y * w + x] = col[y]);
    }
    for row in f.chunks_mut(w) {
        pass(row);
    }
    (0..width * height).map(|k| f[(k / width + 1) * w + k % width + 1].sqrt()).collect()
}

fn disk(r: usize) -> Vec<(isize, isize)> {
    let r = r as isize;
    (-r..=r).flat_map(|y| (-r..=r).map(move |x| (y, x))).filter(|(y, x)| x * x + y * y <= r * r).collect()
}

/// The pixels a round brush covers along `pts`.
fn stamp(mask: &mut [bool], width: usize, height: usize, pts: &[(usize, usize)], brush: &[(isize, isize)]) {
    for &(y, x) in pts {
        for &(dy, dx) in brush {
            let (yy, xx) = (y as isize + dy, x as isize + dx);
            if yy >= 0 && xx >= 0 && (yy as usize) < height && (xx as usize) < width {
                mask[yy as usize * width + xx as usize] = true;
            }
        }
    }
}

fn count_union(a: &[bool], b: &[bool]) -> usize {
    a.iter().zip(b).filter(|(a, b)| **a || **b).count()
}

/// Strokes for one class inside `region` until about `target` pixels are painted.
fn strokes_for_class(
    region: &[bool],
    width: usize,
    height: usize,
    target: f64,
    rng: &mut Rng,
    p: &StrokeParams,
) -> Vec<bool> {
    let n_px = width * height;
    let mut painted = vec![false; n_px];
    let dist = distance_inside(region, width, height);
    let mut margin = p.margin;
    let mut safe: Vec<bool> = dist.iter().map(|&d| d > (p.radius + margin) as f64).collect();
    while !safe.iter().any(|&s| s) && margin > 0 {
        margin -= 1;
        safe = dist.iter().map(|&d| d > (p.radius + margin) as f64).collect();
    }
    if !safe.iter().any(|&s| s) || target <= 0.0 {
        return painted;
    }
    let brush = disk(p.radius);
    let disk_area = brush.len() as f64;
    let brush_width = (2 * p.radius + 1) as f64;
    let mut n = p.min_strokes + rng.below(p.max_strokes - p.min_strokes + 1);
    n = n.min((target / (1.2 * disk_area)) as usize).max(1);
    let safe_px: Vec<usize> = (0..n_px).filter(|&k| safe[k]).collect();
    let mut centres: Vec<(usize, usize)> = Vec::new();
    let mut taken = vec![false; n_px];
    let inside = |y: isize, x: isize, safe: &[bool]| {
        y >= 0 && x >= 0 && (y as usize) < height && (x as usize) < width && safe[y as usize * width + x as usize]
    };
    let mut k = 0;
    while k < n + p.max_extra {
        let remaining = target - painted.iter().filter(|&&b| b).count() as f64;
        if remaining < 0.5 * disk_area {
            break;
        }
        let per = remaining / n.saturating_sub(k).max(1) as f64;
        let length = ((per - disk_area) / brush_width).max(0.0);
        // Start: the best of the candidates, farthest from this class's earlier strokes.
        let cands: Vec<(usize, usize)> =
            (0..p.candidates).map(|_| safe_px[rng.below(safe_px.len())]).map(|q| (q / width, q % width)).collect();
        let start = if centres.is_empty() {
            cands[rng.below(cands.len())]
        } else {
            let every = (centres.len() / 400).max(1);
            let score = |c: &(usize, usize)| {
                centres
                    .iter()
                    .step_by(every)
                    .map(|e| (c.0 as f64 - e.0 as f64).powi(2) + (c.1 as f64 - e.1 as f64).powi(2))
                    .fold(f64::INFINITY, f64::min)
            };
            let jittered: Vec<f64> = cands.iter().map(|c| score(c) + rng.unit()).collect();
            cands[(0..cands.len()).max_by(|&a, &b| jittered[a].total_cmp(&jittered[b])).unwrap()]
        };
        // Heading: among twelve directions with room for the whole stroke, else the roomiest.
        let base = rng.uniform(0.0, std::f64::consts::TAU);
        let heads: Vec<f64> = (0..12).map(|i| base + i as f64 * std::f64::consts::TAU / 12.0).collect();
        let free_run = |h: f64| {
            let mut run = length as usize;
            for s in 1..=length as usize {
                let (y, x) = (
                    (start.0 as f64 + s as f64 * h.sin()).round() as isize,
                    (start.1 as f64 + s as f64 * h.cos()).round() as isize,
                );
                if !inside(y, x, &safe) {
                    run = s - 1;
                    break;
                }
            }
            run
        };
        let runs: Vec<usize> = heads.iter().map(|&h| free_run(h)).collect();
        // (As the eval-kit has it: a run is counted in whole pixels, so a stroke of fractional
        // length never has "room" and takes the roomiest direction.)
        let good: Vec<usize> = (0..12).filter(|&i| runs[i] as f64 >= length).collect();
        let mut heading = if good.is_empty() {
            heads[(0..12).max_by_key(|&i| (runs[i], std::cmp::Reverse(i))).unwrap()]
        } else {
            heads[good[rng.below(good.len())]]
        };
        // The walk: a gentle curve, at most about ±0.8 rad over the stroke.
        let turn = rng.uniform(-0.8, 0.8) / length.max(20.0);
        let (mut y, mut x) = (start.0 as f64, start.1 as f64);
        let mut pts = vec![start];
        for _ in 0..length as usize {
            heading += turn + 0.01 * rng.normal();
            let step = [0.0, 0.35, -0.35, 0.7, -0.7, 1.2, -1.2, 1.6, -1.6].into_iter().find(|&d| {
                let (ny, nx) = ((y + (heading + d).sin()).round() as isize, (x + (heading + d).cos()).round() as isize);
                inside(ny, nx, &safe) && !taken[ny as usize * width + nx as usize]
            });
            let Some(d) = step else { break };
            heading += d;
            y += heading.sin();
            x += heading.cos();
            let q = (y.round() as usize, x.round() as usize);
            if q != *pts.last().unwrap() {
                pts.push(q);
            }
        }
        let mut stroke = vec![false; n_px];
        stamp(&mut stroke, width, height, &pts, &brush);
        // Within the budget: trim an over-long stroke's tail.
        if count_union(&painted, &stroke) as f64 > target * 1.05 && pts.len() > 1 {
            let over = |m: usize| {
                let mut s = vec![false; n_px];
                stamp(&mut s, width, height, &pts[..m], &brush);
                count_union(&painted, &s) as f64 > target * 1.05
            };
            let (mut lo, mut hi) = (1, pts.len());
            while lo < hi {
                let mid = (lo + hi) / 2;
                if over(mid) {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            pts.truncate((lo - 1).max(1));
            stroke = vec![false; n_px];
            stamp(&mut stroke, width, height, &pts, &brush);
        }
        painted.iter_mut().zip(&stroke).for_each(|(p, s)| *p |= s);
        taken.iter_mut().zip(&stroke).for_each(|(t, s)| *t |= s);
        centres.extend_from_slice(&pts);
        k += 1;
    }
    debug_assert!(painted.iter().zip(region).all(|(p, r)| !p || *r), "a stroke left its region");
    painted
}

/// Which truth ids a person paints as drivable and which as obstacle.
#[derive(Debug, Clone, Copy)]
pub struct Ids<'a> {
    pub drivable: &'a [u8],
    pub obstacle: &'a [u8],
}

/// A stroke mask (0 unlabelled, 1 drivable, 2 obstacle) from `truth` (class ids, `width` wide):
/// `budget` is the share of the whole frame painted, half of it for each class, inside `roi`.
pub fn make_strokes(
    truth: &[u8],
    width: usize,
    ids: Ids,
    budget: f64,
    seed: u64,
    roi: Option<Roi>,
    p: &StrokeParams,
) -> Vec<u8> {
    let (drivable, obstacle) = (ids.drivable, ids.obstacle);
    let height = truth.len() / width.max(1);
    let mut rng = Rng::keyed(seed, &[0x5717_0c5e]);
    let total = budget * (width * height) as f64;
    let mut out = vec![0u8; truth.len()];
    for (id, ids, share) in [(1u8, drivable, p.split), (2u8, obstacle, 1.0 - p.split)] {
        let region: Vec<bool> = (0..truth.len())
            .map(|k| ids.contains(&truth[k]) && roi.is_none_or(|r| r.contains(k % width, k / width, width, height)))
            .collect();
        let painted = strokes_for_class(&region, width, height, total * share, &mut rng, p);
        painted.iter().zip(out.iter_mut()).filter(|(p, _)| **p).for_each(|(_, o)| *o = id);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_are_euclidean_to_the_nearest_outside_pixel() {
        // A 7×5 region with one hole at (3, 2): corners are 1 from the frame's edge.
        let (w, h) = (7, 5);
        let mut region = vec![true; w * h];
        region[2 * w + 3] = false;
        let d = distance_inside(&region, w, h);
        assert_eq!(d[0], 1.0);
        assert_eq!(d[2 * w + 3], 0.0);
        assert_eq!(d[2 * w + 2], 1.0);
        assert!((d[w + 2] - 2f64.sqrt()).abs() < 1e-12, "{}", d[w + 2]);
        assert_eq!(d[2 * w + 1], 2.0, "two to the left edge, two to the hole");
        // Brute force agrees everywhere.
        for k in 0..w * h {
            let (x, y) = ((k % w) as f64, (k / w) as f64);
            let mut best = f64::INFINITY;
            for yy in -1..=h as i64 {
                for xx in -1..=w as i64 {
                    let out =
                        yy < 0 || xx < 0 || yy >= h as i64 || xx >= w as i64 || !region[yy as usize * w + xx as usize];
                    if out {
                        best = best.min(((x - xx as f64).powi(2) + (y - yy as f64).powi(2)).sqrt());
                    }
                }
            }
            assert!((d[k] - if region[k] { best } else { 0.0 }).abs() < 1e-9, "pixel {k}: {} vs {best}", d[k]);
        }
    }

    const IDS: Ids = Ids { drivable: &[1], obstacle: &[2] };

    #[test]
    fn strokes_stay_inside_their_class_and_the_roi_within_budget() {
        // Left third drivable, a strip of ignore, the rest obstacle.
        let (w, h) = (240, 160);
        let truth: Vec<u8> = (0..w * h)
            .map(|k| match k % w {
                x if x < 80 => 1,
                x if x < 90 => 0,
                _ => 2,
            })
            .collect();
        for (budget, seed) in [(0.0025, 0), (0.01, 1), (0.02, 2)] {
            let m = make_strokes(&truth, w, IDS, budget, seed, None, &StrokeParams::default());
            let painted = m.iter().filter(|&&v| v != 0).count() as f64;
            let target = budget * (w * h) as f64;
            assert!(
                painted <= 1.06 * target && painted >= 0.5 * target,
                "budget {budget}: {painted} painted for {target}"
            );
            for (k, &v) in m.iter().enumerate() {
                if v != 0 {
                    assert_eq!(v, truth[k], "a stroke of class {v} on truth {}", truth[k]);
                    // Never within radius + margin (7 px) of another class or the frame's edge.
                    let (x, y) = (k % w, k / w);
                    assert!(x >= 3 && y >= 3 && x < w - 3 && y < h - 3, "({x}, {y}) by the edge");
                }
            }
            assert!(m.contains(&1) && m.contains(&2));
            assert_eq!(m, make_strokes(&truth, w, IDS, budget, seed, None, &StrokeParams::default()), "deterministic");
        }
        let m = make_strokes(&truth, w, IDS, 0.01, 0, Some(Roi::LEFT_HALF), &StrokeParams::default());
        assert!(m.iter().enumerate().all(|(k, &v)| v == 0 || k % w < w / 2), "strokes outside the ROI");
        assert_ne!(
            m,
            make_strokes(&truth, w, IDS, 0.01, 1, Some(Roi::LEFT_HALF), &StrokeParams::default()),
            "seeds differ"
        );
    }

    #[test]
    fn rois_round_as_python_does() {
        // 0.5 × 225 = 112.5 rounds to 112 (half to even), not 113.
        assert!(Roi::RIGHT_HALF.contains(112, 0, 225, 10) && !Roi::RIGHT_HALF.contains(111, 0, 225, 10));
        assert!(Roi::LEFT_HALF.contains(111, 0, 225, 10) && !Roi::LEFT_HALF.contains(112, 0, 225, 10));
    }
}
