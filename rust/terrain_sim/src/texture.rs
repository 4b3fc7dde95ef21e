//! Surface appearance: per-class albedo modulated by band-limited value noise in world
//! coordinates, so the left and right cameras see the same texture (block matching needs it) and
//! distant surfaces do not alias into noise that differs between the two views.

use crate::rng::hash3;
use crate::scene::Class;

fn lattice(x: i64, y: i64, z: i64, seed: u64) -> f64 {
    (hash3(x, y, z, seed) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Trilinear value noise in [-1, 1] with unit lattice spacing.
fn value_noise(p: [f64; 3], seed: u64) -> f64 {
    let f = [p[0].floor(), p[1].floor(), p[2].floor()];
    let i = [f[0] as i64, f[1] as i64, f[2] as i64];
    let t = [smooth(p[0] - f[0]), smooth(p[1] - f[1]), smooth(p[2] - f[2])];
    let mut acc = 0.0;
    for corner in 0..8 {
        let (dx, dy, dz) = (corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
        let w = (if dx == 1 { t[0] } else { 1.0 - t[0] })
            * (if dy == 1 { t[1] } else { 1.0 - t[1] })
            * (if dz == 1 { t[2] } else { 1.0 - t[2] });
        acc += w * lattice(i[0] + dx as i64, i[1] + dy as i64, i[2] + dz as i64, seed);
    }
    acc
}

/// Fractal noise whose octaves finer than about two pixel footprints fade out.
/// `wavelength_m` is the coarsest octave; `footprint_m` the size of one pixel on the surface.
fn fbm(p: [f64; 3], wavelength_m: f64, octaves: u32, footprint_m: f64, seed: u64) -> f64 {
    let (mut sum, mut amp, mut lambda) = (0.0, 1.0, wavelength_m);
    for o in 0..octaves {
        let fade = ((lambda / footprint_m - 2.0) / 2.0).clamp(0.0, 1.0);
        if fade == 0.0 {
            break;
        }
        let q = [p[0] / lambda, p[1] / lambda, p[2] / lambda];
        sum += fade * amp * value_noise(q, seed.wrapping_add(o as u64 * 7919));
        amp *= 0.7;
        lambda *= 0.5;
    }
    sum
}

/// Linear RGB albedo in [0, 1] of a surface of `class` at world point `p` [m].
pub fn albedo(class: Class, p: [f64; 3], footprint_m: f64, seed: u64) -> [f64; 3] {
    let (base, wavelength, octaves, contrast, tint): ([f64; 3], f64, u32, f64, [f64; 3]) = match class {
        Class::None => return [0.0; 3],
        Class::Gravel => ([0.58, 0.55, 0.49], 0.16, 7, 0.55, [0.05, 0.04, 0.02]),
        Class::ShortGrass => ([0.26, 0.46, 0.16], 0.2, 7, 0.5, [0.08, 0.1, 0.02]),
        Class::Mud => ([0.30, 0.23, 0.15], 0.3, 7, 0.35, [0.02, 0.02, 0.01]),
        Class::TallGrass => ([0.50, 0.55, 0.22], 0.12, 5, 0.55, [0.1, 0.08, 0.02]),
        Class::Rock => ([0.45, 0.44, 0.42], 0.1, 4, 0.5, [0.02, 0.02, 0.02]),
        Class::Box => ([0.62, 0.46, 0.27], 0.15, 4, 0.35, [0.03, 0.02, 0.01]),
        Class::Post => ([0.36, 0.27, 0.19], 0.08, 4, 0.45, [0.03, 0.02, 0.01]),
        Class::Bush => ([0.14, 0.32, 0.11], 0.1, 5, 0.6, [0.05, 0.08, 0.02]),
    };
    let s = seed.wrapping_add(class as u64 * 1_000_003);
    let n = fbm(p, wavelength, octaves, footprint_m, s);
    // A second, coarse noise shifts the hue a little so regions are not uniformly coloured.
    let hue = fbm(p, 1.5, 2, footprint_m, s ^ 0xABCD);
    let mut out = [0.0; 3];
    for c in 0..3 {
        out[c] = (base[c] * (1.0 + contrast * n) + tint[c] * hue).clamp(0.0, 1.0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_deterministic_and_bounded() {
        for i in 0..1000 {
            let p = [i as f64 * 0.37, i as f64 * -0.11, 0.5];
            let a = value_noise(p, 3);
            assert_eq!(a, value_noise(p, 3));
            assert!((-1.0..=1.0).contains(&a));
        }
    }

    #[test]
    fn far_surfaces_lose_fine_octaves() {
        // With a pixel footprint larger than every octave the texture is the flat base colour.
        let far = albedo(Class::Gravel, [1.3, 2.1, 0.0], 10.0, 1);
        let near = albedo(Class::Gravel, [1.3, 2.1, 0.0], 0.001, 1);
        assert_eq!(far, [0.58, 0.55, 0.49]);
        assert_ne!(near, far);
    }
}
