//! §3.1.2's augmentation of a 128×128 image into a 119×119 training patch: flip (25 %
//! horizontal, 25 % vertical, 25 % both, 25 % none), scale 0.83–1.2, rotation −30°…+30°,
//! shift −5…+5 px horizontally and vertically, crop to 119×119 about the centre. One affine map
//! (flip, then scale and rotation about the centre, then shift), sampled bilinearly with the
//! border repeated.

use crate::rng::Rng;

/// Side of the scaled source image and of the training patch [px] (§3.1.2).
pub const SOURCE: usize = 128;
pub const PATCH: usize = 119;

pub const SCALE: (f64, f64) = (0.83, 1.2);
pub const ROTATION_DEG: (f64, f64) = (-30.0, 30.0);
pub const SHIFT_PX: (f64, f64) = (-5.0, 5.0);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flip {
    None,
    Horizontal,
    Vertical,
    Both,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Augment {
    pub flip: Flip,
    pub scale: f64,
    pub rotation_deg: f64,
    pub shift_px: (f64, f64),
}

impl Augment {
    /// No transformation: the centre crop (validation).
    pub const IDENTITY: Augment = Augment { flip: Flip::None, scale: 1.0, rotation_deg: 0.0, shift_px: (0.0, 0.0) };

    pub fn draw(rng: &mut Rng) -> Augment {
        let flip = [Flip::None, Flip::Horizontal, Flip::Vertical, Flip::Both][rng.below(4)];
        Augment {
            flip,
            scale: rng.uniform(SCALE.0, SCALE.1),
            rotation_deg: rng.uniform(ROTATION_DEG.0, ROTATION_DEG.1),
            shift_px: (rng.uniform(SHIFT_PX.0, SHIFT_PX.1), rng.uniform(SHIFT_PX.0, SHIFT_PX.1)),
        }
    }

    /// The patch (PATCH × PATCH, interleaved RGB f32 in 0–255) of a SOURCE × SOURCE RGB image.
    pub fn apply(&self, src: &[u8]) -> Vec<f32> {
        assert_eq!(src.len(), SOURCE * SOURCE * 3, "augment takes {SOURCE}x{SOURCE} RGB");
        let c_src = (SOURCE as f64 - 1.0) / 2.0;
        let c_dst = (PATCH as f64 - 1.0) / 2.0;
        let (sin, cos) = self.rotation_deg.to_radians().sin_cos();
        let (fx, fy) = match self.flip {
            Flip::None => (1.0, 1.0),
            Flip::Horizontal => (-1.0, 1.0),
            Flip::Vertical => (1.0, -1.0),
            Flip::Both => (-1.0, -1.0),
        };
        let mut out = vec![0.0f32; PATCH * PATCH * 3];
        for y in 0..PATCH {
            for x in 0..PATCH {
                // dst = c_dst + shift + s·R·F·(src − c_src); inverted.
                let (dx, dy) = (
                    (x as f64 - c_dst - self.shift_px.0) / self.scale,
                    (y as f64 - c_dst - self.shift_px.1) / self.scale,
                );
                let (rx, ry) = (cos * dx + sin * dy, -sin * dx + cos * dy);
                let (sx, sy) = (c_src + fx * rx, c_src + fy * ry);
                bilinear(src, sx, sy, &mut out[(y * PATCH + x) * 3..(y * PATCH + x + 1) * 3]);
            }
        }
        out
    }
}

fn bilinear(src: &[u8], x: f64, y: f64, out: &mut [f32]) {
    let m = (SOURCE - 1) as f64;
    let (x, y) = (x.clamp(0.0, m), y.clamp(0.0, m));
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(SOURCE - 1), (y0 + 1).min(SOURCE - 1));
    let (ax, ay) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let at = |xx: usize, yy: usize, c: usize| src[(yy * SOURCE + xx) * 3 + c] as f32;
    for (c, o) in out.iter_mut().enumerate() {
        let top = at(x0, y0, c) * (1.0 - ax) + at(x1, y0, c) * ax;
        let bottom = at(x0, y1, c) * (1.0 - ax) + at(x1, y1, c) * ax;
        *o = top * (1.0 - ay) + bottom * ay;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each draw's parameters follow §3.1.2: flips a quarter each, the rest uniform in range.
    #[test]
    fn draws_follow_the_spec() {
        let n = 40_000;
        let mut rng = Rng::new(7);
        let draws: Vec<Augment> = (0..n).map(|_| Augment::draw(&mut rng)).collect();
        for f in [Flip::None, Flip::Horizontal, Flip::Vertical, Flip::Both] {
            let share = draws.iter().filter(|a| a.flip == f).count() as f64 / n as f64;
            // Binomial sd at n = 40 000: 0.0022; 5 sd.
            assert!((share - 0.25).abs() < 0.011, "{f:?}: {share}");
        }
        let check = |name: &str, v: Vec<f64>, (lo, hi): (f64, f64)| {
            assert!(v.iter().all(|&x| x >= lo && x < hi), "{name} out of [{lo}, {hi})");
            // Uniform: a tenth of the draws in each tenth of the range (sd 0.0015; 5 sd).
            for k in 0..10 {
                let (a, b) = (lo + (hi - lo) * k as f64 / 10.0, lo + (hi - lo) * (k + 1) as f64 / 10.0);
                let share = v.iter().filter(|&&x| x >= a && x < b).count() as f64 / v.len() as f64;
                assert!((share - 0.1).abs() < 0.0075, "{name}: {share} of draws in [{a:.3}, {b:.3})");
            }
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            assert!((mean - (lo + hi) / 2.0).abs() < 0.01 * (hi - lo), "{name}: mean {mean}");
        };
        check("scale", draws.iter().map(|a| a.scale).collect(), SCALE);
        check("rotation", draws.iter().map(|a| a.rotation_deg).collect(), ROTATION_DEG);
        check("shift x", draws.iter().map(|a| a.shift_px.0).collect(), SHIFT_PX);
        check("shift y", draws.iter().map(|a| a.shift_px.1).collect(), SHIFT_PX);
        // x and y shifts are drawn independently.
        let cov = draws.iter().map(|a| a.shift_px.0 * a.shift_px.1).sum::<f64>() / n as f64;
        assert!(cov.abs() < 0.3, "shift covariance {cov}");
    }

    /// A source whose pixel encodes its own coordinates: (x, y, 0).
    fn coords() -> Vec<u8> {
        (0..SOURCE * SOURCE).flat_map(|i| [(i % SOURCE) as u8, (i / SOURCE) as u8, 0]).collect()
    }

    fn at(p: &[f32], x: usize, y: usize) -> (f32, f32) {
        (p[(y * PATCH + x) * 3], p[(y * PATCH + x) * 3 + 1])
    }

    #[test]
    fn the_map_does_what_each_parameter_says() {
        let src = coords();
        // Identity: the centre crop (4.5 px margin each side).
        let p = Augment::IDENTITY.apply(&src);
        assert_eq!(at(&p, 0, 0), (4.5, 4.5));
        assert_eq!(at(&p, 118, 118), (122.5, 122.5));
        // Flips mirror about the centre.
        let h = Augment { flip: Flip::Horizontal, ..Augment::IDENTITY }.apply(&src);
        assert_eq!(at(&h, 0, 10), (122.5, 14.5));
        let v = Augment { flip: Flip::Vertical, ..Augment::IDENTITY }.apply(&src);
        assert_eq!(at(&v, 10, 0), (14.5, 122.5));
        let b = Augment { flip: Flip::Both, ..Augment::IDENTITY }.apply(&src);
        assert_eq!(at(&b, 0, 0), (122.5, 122.5));
        // A shift of (+5, −3) moves content right 5 and up 3.
        let s = Augment { shift_px: (5.0, -3.0), ..Augment::IDENTITY }.apply(&src);
        assert_eq!(at(&s, 20, 20), (19.5, 27.5));
        // Scale 1.2 about the centre: 10 px from the centre in the patch is 10 / 1.2 in the source.
        let z = Augment { scale: 1.2, ..Augment::IDENTITY }.apply(&src);
        let (x, _) = at(&z, 69, 59);
        assert!((x - (63.5 + 10.0 / 1.2) as f32).abs() < 1e-3, "{x}");
        // Rotation by +30°: a point right of the centre comes from 30° the other way round.
        let r = Augment { rotation_deg: 30.0, ..Augment::IDENTITY }.apply(&src);
        let (x, y) = at(&r, 79, 59);
        let (want_x, want_y) = (63.5 + 20.0 * 30f64.to_radians().cos(), 63.5 - 20.0 * 30f64.to_radians().sin());
        assert!(
            (x as f64 - want_x).abs() < 1e-3 && (y as f64 - want_y).abs() < 1e-3,
            "({x}, {y}) vs ({want_x}, {want_y})"
        );
    }
}
