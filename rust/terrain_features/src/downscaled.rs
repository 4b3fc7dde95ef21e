//! Any backbone on a shrunk frame (`<name>/<n>`), for computers that cannot label full frames
//! at the camera's rate.

use crate::contract::{Backbone, FeatureGrid};
use rayon::prelude::*;

/// Another backbone run on the frame shrunk `factor` times in each direction (box average),
/// its grid given in the full frame's pixels: `factor`² fewer pixels through the network, for
/// computers that cannot label full frames at the camera's rate. Named `<inner>/<factor>`
/// (e.g. `efficientnet-lite0/2`): a model records it, since features at another scale are
/// another feature space.
pub struct Downscaled {
    inner: Box<dyn Backbone>,
    factor: usize,
    name: String,
}

impl Downscaled {
    pub fn new(inner: Box<dyn Backbone>, factor: usize) -> Downscaled {
        assert!(factor >= 1, "a downscale factor of at least 1");
        let name = format!("{}/{factor}", inner.name());
        Downscaled { inner, factor, name }
    }
}

/// `rgb` (interleaved, width × height) averaged over `f` × `f` blocks, rounded; a partial last
/// block row or column is dropped. Returns the pixels and the new size.
pub fn shrink(rgb: &[u8], width: usize, height: usize, f: usize) -> (Vec<u8>, usize, usize) {
    let (w, h) = (width / f, height / f);
    if w == 0 || h == 0 {
        return (Vec::new(), w, h); // nothing left (rayon's chunks of 0 would panic)
    }
    let mut out = vec![0u8; w * h * 3];
    let n = (f * f) as u32;
    if f == 2 {
        // The usual factor, with the block's rows and the divisor known to the compiler: the
        // same sums and the same rounding, without a division per value.
        out.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
            let (top, bottom) = (&rgb[2 * y * width * 3..][..2 * w * 3], &rgb[(2 * y + 1) * width * 3..][..2 * w * 3]);
            for ((o, t), b) in row.chunks_exact_mut(3).zip(top.chunks_exact(6)).zip(bottom.chunks_exact(6)) {
                for c in 0..3 {
                    let sum = t[c] as u32 + t[3 + c] as u32 + b[c] as u32 + b[3 + c] as u32;
                    o[c] = ((sum + 2) / 4) as u8;
                }
            }
        });
        return (out, w, h);
    }
    out.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            for c in 0..3 {
                let mut sum = 0u32;
                for dy in 0..f {
                    let line = &rgb[((y * f + dy) * width + x * f) * 3..];
                    for dx in 0..f {
                        sum += line[dx * 3 + c] as u32;
                    }
                }
                row[x * 3 + c] = ((sum + n / 2) / n) as u8;
            }
        }
    });
    (out, w, h)
}

impl Backbone for Downscaled {
    fn name(&self) -> &str {
        &self.name
    }
    fn weights_sha256(&self) -> &str {
        self.inner.weights_sha256()
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn stride(&self) -> usize {
        self.inner.stride() * self.factor
    }
    fn receptive_field(&self) -> usize {
        self.inner.receptive_field() * self.factor
    }
    fn features(&self, rgb: &[u8], width: usize, height: usize) -> FeatureGrid {
        let f = self.factor;
        let (small, w, h) = shrink(rgb, width, height, f);
        let g = self.inner.features(&small, w, h);
        // Small pixel p covers full pixels f·p … f·p + f − 1: its centre is f·p + (f − 1)/2.
        FeatureGrid { stride: g.stride * f, offset: g.offset * f as f32 + (f as f32 - 1.0) / 2.0, ..g }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in backbone: one cell per 4 px, the cell's feature its top-left pixel's red.
    struct Corner;
    impl Backbone for Corner {
        fn name(&self) -> &str {
            "corner"
        }
        fn weights_sha256(&self) -> &str {
            "00"
        }
        fn dim(&self) -> usize {
            1
        }
        fn stride(&self) -> usize {
            4
        }
        fn receptive_field(&self) -> usize {
            4
        }
        fn features(&self, rgb: &[u8], width: usize, height: usize) -> FeatureGrid {
            let (rows, cols) = (height / 4, width / 4);
            let data = (0..rows * cols).map(|k| rgb[((k / cols) * 4 * width + (k % cols) * 4) * 3] as f32).collect();
            FeatureGrid { rows, cols, dim: 1, stride: 4, offset: 1.5, data }
        }
    }

    #[test]
    fn a_downscaled_backbone_sees_the_shrunk_frame_on_the_full_frames_grid() {
        // Red = column index: after 2×2 averaging, small column j is (2j + 2j + 1) / 2 rounded.
        let (w, h) = (34, 17);
        let rgb: Vec<u8> = (0..w * h).flat_map(|i| [(i % w) as u8, 7, 9]).collect();
        let (small, sw, sh) = shrink(&rgb, w, h, 2);
        assert_eq!((sw, sh), (17, 8), "the odd last row and column dropped");
        assert_eq!(
            (small[0], small[1], small[2], small[3 * 5]),
            (1, 7, 9, 11),
            "(0 + 1 + 0 + 1) / 4 rounds to 1 (0.5 up)"
        );
        let d = Downscaled::new(Box::new(Corner), 2);
        assert_eq!((d.name(), d.stride(), d.receptive_field(), d.dim()), ("corner/2", 8, 8, 1));
        let g = d.features(&rgb, w, h);
        assert_eq!((g.rows, g.cols, g.stride), (2, 4, 8));
        // Small cell 0 centres on small pixel 1.5, i.e. full pixels 3 and 4: 3.5.
        assert_eq!(g.offset, 3.5);
        assert_eq!(g.data[1], small[4 * 3] as f32, "cell 1 is small pixel 4's red");
    }

    #[test]
    fn every_factor_is_the_rounded_mean_of_its_block() {
        let (w, h) = (37, 23);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| ((i * 7919 + i / 5) % 256) as u8).collect();
        for f in 1..=4 {
            let (small, sw, sh) = shrink(&rgb, w, h, f);
            assert_eq!((sw, sh), (w / f, h / f));
            for (k, &got) in small.iter().enumerate() {
                let (x, y, c) = ((k / 3) % sw, (k / 3) / sw, k % 3);
                let sum: u32 = (0..f * f).map(|i| rgb[((y * f + i / f) * w + x * f + i % f) * 3 + c] as u32).sum();
                let n = (f * f) as u32;
                assert_eq!(got as u32, (sum + n / 2) / n, "factor {f}, small pixel ({x}, {y}), channel {c}");
            }
        }
    }
}
