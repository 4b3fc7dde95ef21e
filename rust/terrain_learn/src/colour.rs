//! Colour and texture of a frame at the superpixels' working resolution: CIELAB (sRGB, D65
//! white) per pixel and the magnitude of the lightness gradient (3×3 Sobel), the cues that
//! segment surfaces and that, beside the ConvNet's, tell a person's classes apart at low label
//! budgets.

use rayon::prelude::*;

/// sRGB gamma decoded, per 8-bit value.
fn linear_table() -> [f32; 256] {
    std::array::from_fn(|v| {
        let c = v as f32 / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    })
}

const E: f32 = 216.0 / 24389.0;
const K: f32 = 24389.0 / 27.0;

/// The cube root as musl's `cbrtf` takes it (an estimate from the exponent's bits, then two
/// Newton steps in f64), the algorithm of Rust's own `f32::cbrt` here: the same value to the
/// bit for every float the colour conversion feeds it (all 74 million from `E` to 4 checked),
/// and, free of branches and calls, it vectorises. For positive normal floats only.
#[inline(always)]
fn cbrt_positive(x: f32) -> f32 {
    const B1: u32 = 709_958_130;
    let t = f32::from_bits(x.to_bits() / 3 + B1) as f64;
    let xd = x as f64;
    let r = t * t * t;
    let t = t * (xd + xd + r) / (xd + r + r);
    let r = t * t * t;
    (t * (xd + xd + r) / (xd + r + r)) as f32
}

#[inline(always)]
fn lab_f(t: f32) -> f32 {
    // Both sides computed and one kept: a select the compiler vectorises, not a branch.
    let linear = (K * t + 16.0) / 116.0;
    let root = cbrt_positive(t.max(E));
    if t > E {
        root
    } else {
        linear
    }
}

/// Pixels converted a batch at a time: the XYZ of each gathered first, then `lab_f` over the
/// batch's values side by side.
const BATCH: usize = 256;

/// CIELAB of interleaved RGB (L in 0..100, a and b about −100..100), 3 floats per pixel.
pub fn lab(rgb: &[u8]) -> Vec<f32> {
    let lin = linear_table();
    let mut out = vec![0.0f32; rgb.len()];
    out.par_chunks_mut(3 * 1024).zip(rgb.par_chunks(3 * 1024)).for_each(|(o, px)| {
        for (o, px) in o.chunks_mut(3 * BATCH).zip(px.chunks(3 * BATCH)) {
            lab_batch(&lin, px, o);
        }
    });
    out
}

fn lab_batch(lin: &[f32; 256], px: &[u8], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            return unsafe { lab_batch_avx512(lin, px, out) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { lab_batch_avx2(lin, px, out) };
        }
    }
    lab_batch_body(lin, px, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn lab_batch_avx512(lin: &[f32; 256], px: &[u8], out: &mut [f32]) {
    lab_batch_body(lin, px, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lab_batch_avx2(lin: &[f32; 256], px: &[u8], out: &mut [f32]) {
    lab_batch_body(lin, px, out)
}

/// Compiled once per instruction set above; no fused multiply-adds (Rust does not contract
/// them), so every instruction set gives the same values.
#[inline(always)]
fn lab_batch_body(lin: &[f32; 256], px: &[u8], out: &mut [f32]) {
    let n = px.len() / 3;
    let (mut fx, mut fy, mut fz) = ([0.0f32; BATCH], [0.0f32; BATCH], [0.0f32; BATCH]);
    for (i, p) in px.chunks_exact(3).enumerate() {
        let (r, g, b) = (lin[p[0] as usize], lin[p[1] as usize], lin[p[2] as usize]);
        // sRGB → XYZ, each divided by the D65 white's.
        fx[i] = (0.412_456_4 * r + 0.357_576_1 * g + 0.180_437_5 * b) / 0.950_47;
        fy[i] = 0.212_672_9 * r + 0.715_152_2 * g + 0.072_175 * b;
        fz[i] = (0.019_333_9 * r + 0.119_192 * g + 0.950_304_1 * b) / 1.088_83;
    }
    for f in [&mut fx, &mut fy, &mut fz] {
        for v in f[..n].iter_mut() {
            *v = lab_f(*v);
        }
    }
    for (i, o) in out.chunks_exact_mut(3).enumerate() {
        o[0] = 116.0 * fy[i] - 16.0;
        o[1] = 500.0 * (fx[i] - fy[i]);
        o[2] = 200.0 * (fy[i] - fz[i]);
    }
}

/// Magnitude of the 3×3 Sobel gradient of the L channel of `lab` (width × height), edges
/// replicated.
pub fn lightness_gradient(lab: &[f32], width: usize, height: usize) -> Vec<f32> {
    let l = |x: isize, y: isize| {
        lab[3 * ((y.clamp(0, height as isize - 1) as usize) * width + x.clamp(0, width as isize - 1) as usize)]
    };
    let mut out = vec![0.0f32; width * height];
    out.par_chunks_mut(width.max(1)).enumerate().for_each(|(y, row)| {
        let y = y as isize;
        for (x, o) in row.iter_mut().enumerate() {
            let x = x as isize;
            let gx = (l(x + 1, y - 1) + 2.0 * l(x + 1, y) + l(x + 1, y + 1))
                - (l(x - 1, y - 1) + 2.0 * l(x - 1, y) + l(x - 1, y + 1));
            let gy = (l(x - 1, y + 1) + 2.0 * l(x, y + 1) + l(x + 1, y + 1))
                - (l(x - 1, y - 1) + 2.0 * l(x, y - 1) + l(x + 1, y - 1));
            *o = (gx * gx + gy * gy).sqrt();
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lab_of_known_colours() {
        let l = lab(&[255, 255, 255, 0, 0, 0, 255, 0, 0, 128, 128, 128]);
        let near = |a: f32, b: f32| (a - b).abs() < 0.05;
        assert!(near(l[0], 100.0) && near(l[1], 0.0) && near(l[2], 0.0), "white {:?}", &l[..3]);
        assert!(near(l[3], 0.0) && near(l[4], 0.0) && near(l[5], 0.0), "black {:?}", &l[3..6]);
        // sRGB red: L 53.24, a 80.09, b 67.20 (the usual published values).
        assert!(
            (l[6] - 53.24).abs() < 0.1 && (l[7] - 80.09).abs() < 0.2 && (l[8] - 67.20).abs() < 0.2,
            "red {:?}",
            &l[6..9]
        );
        assert!((l[9] - 53.59).abs() < 0.1 && l[10].abs() < 0.05 && l[11].abs() < 0.05, "grey {:?}", &l[9..]);
    }

    #[test]
    fn lab_is_the_formula_with_the_standard_cube_root_to_the_bit() {
        let lin = linear_table();
        let f = |t: f32| if t > E { t.cbrt() } else { (K * t + 16.0) / 116.0 };
        // Every 3rd level of each channel, and the extremes: 86³ colours, a batch's tail too.
        let levels: Vec<u8> = (0..=255u8).step_by(3).chain([254, 255]).collect();
        let mut rgb = Vec::new();
        for &r in &levels {
            for &g in &levels {
                for &b in &levels {
                    rgb.extend([r, g, b]);
                }
            }
        }
        let got = lab(&rgb);
        for (p, l) in rgb.chunks_exact(3).zip(got.chunks_exact(3)) {
            let (r, g, b) = (lin[p[0] as usize], lin[p[1] as usize], lin[p[2] as usize]);
            let x = (0.412_456_4 * r + 0.357_576_1 * g + 0.180_437_5 * b) / 0.950_47;
            let y = 0.212_672_9 * r + 0.715_152_2 * g + 0.072_175 * b;
            let z = (0.019_333_9 * r + 0.119_192 * g + 0.950_304_1 * b) / 1.088_83;
            let want = [116.0 * f(y) - 16.0, 500.0 * (f(x) - f(y)), 200.0 * (f(y) - f(z))];
            assert_eq!(
                l.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "colour {p:?}"
            );
        }
    }

    #[test]
    fn gradient_is_zero_on_flat_and_strong_on_an_edge() {
        let (w, h) = (8, 4);
        let rgb: Vec<u8> = (0..w * h).flat_map(|i| if i % w < 4 { [0u8; 3] } else { [255u8; 3] }).collect();
        let g = lightness_gradient(&lab(&rgb), w, h);
        assert_eq!(g[0], 0.0);
        assert_eq!(g[w - 1], 0.0);
        // Across the black/white edge: 4 × 100 (Sobel's weights sum to 4 on each side).
        assert!((g[3] - 400.0).abs() < 0.5 && (g[4] - 400.0).abs() < 0.5, "{:?}", &g[..w]);
    }
}
