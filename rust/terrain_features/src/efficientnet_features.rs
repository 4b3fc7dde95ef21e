//! The default backbone: EfficientNet-Lite0's first blocks as a hypercolumn on a stride-4 grid.

use crate::contract::{Backbone, BackboneError, FeatureGrid};
use crate::efficientnet::{self, EfficientNetLite0};
use crate::net_graph::{Activation, NetGraph, Op};
use crate::ops::Map;
use crate::weights;
use rayon::prelude::*;
use std::path::Path;

/// EfficientNet-Lite0 truncated after block 7, as a hypercolumn on a stride-4 grid: the outputs
/// of blocks 0 (stride 2, 16 channels: colour and fine texture) and 2 (stride 4, 24) averaged
/// over each cell, block 4 (stride 8, 40 channels, receptive field 67 px ≥ the paper's 59 × 59
/// patches) as is, and block 7 (stride 16, 80 channels, 147 px of context) bilinearly
/// upsampled: 160 values per cell. Fine taps keep surfaces apart whose larger context looks
/// alike at a distance (a far mud puddle and far gravel).
pub struct EfficientNetFeatures {
    net: EfficientNetLite0,
    sha256: String,
}

/// The blocks tapped, and where the network is truncated.
pub const TAPS: [usize; 4] = [0, 2, 4, 7];
/// The tap whose grid the hypercolumn uses; the GPU path assembles the same channel blocks.
pub const BASE_TAP: usize = 2;

impl EfficientNetFeatures {
    pub fn load(path: &Path) -> Result<Self, BackboneError> {
        let w = weights::load(path)?;
        let found = w.metadata.get("backbone").cloned().unwrap_or_default();
        if found != efficientnet::NAME {
            return Err(BackboneError::WrongWeights {
                path: path.display().to_string(),
                found,
                wanted: efficientnet::NAME.into(),
            });
        }
        Ok(EfficientNetFeatures {
            net: EfficientNetLite0::from_weights(&w.tensors, TAPS[TAPS.len() - 1] + 1)?,
            sha256: w.sha256,
        })
    }

    /// The truncated network whose taps [`TAPS`] make the hypercolumn.
    pub fn net(&self) -> &EfficientNetLite0 {
        &self.net
    }
}

/// The hypercolumn on the grid of `base` (stride `sb` px): each cell's channels are, in the
/// order of `taps`, a finer tap averaged over the block of its cells inside the base cell,
/// the base tap itself, or a coarser tap bilinearly upsampled (cell centres matched: a
/// stride-s SAME stack centres cell j near s·j + (s − 1)/2). `taps`: (map, stride [px]).
/// One pass writing the output, rows in parallel.
pub fn hypercolumn(base: (usize, usize), sb: usize, taps: &[(&Map, usize)]) -> Map {
    let (h, w) = base;
    let c: usize = taps.iter().map(|(m, _)| m.c).sum();
    let centre = |j: usize, s: usize| s as f32 * j as f32 + (s as f32 - 1.0) / 2.0;
    // Per coarse tap, each base column's and row's two cells and the weight of the second.
    let axis = |n: usize, len: usize, sc: usize| -> Vec<(usize, usize, f32)> {
        (0..n)
            .map(|j| {
                let g = ((centre(j, sb) - (sc as f32 - 1.0) / 2.0) / sc as f32).clamp(0.0, (len - 1) as f32);
                let i0 = g.floor() as usize;
                (i0, (i0 + 1).min(len - 1), g - g.floor())
            })
            .collect()
    };
    let coarse: Vec<Option<(Vec<_>, Vec<_>)>> =
        taps.iter().map(|&(m, s)| (s > sb).then(|| (axis(w, m.w, s), axis(h, m.h, s)))).collect();
    // Every value is written once below, so the 160 channels a cell are not zeroed first.
    let mut data: Vec<f32> = Vec::with_capacity(h * w * c);
    data.spare_capacity_mut()[..h * w * c].par_chunks_mut(w * c).enumerate().for_each_init(
        Vec::new,
        |sum, (y, row)| {
            for x in 0..w {
                let mut dst = &mut row[x * c..(x + 1) * c];
                for (&(m, s), axes) in taps.iter().zip(&coarse) {
                    let (here, rest) = dst.split_at_mut(m.c);
                    dst = rest;
                    if let Some((cols, rows)) = axes {
                        let ((x0, x1, fx), (y0, y1, fy)) = (cols[x], rows[y]);
                        let (a, b, cc, d) = (m.at(y0, x0), m.at(y0, x1), m.at(y1, x0), m.at(y1, x1));
                        for (k, o) in here.iter_mut().enumerate() {
                            o.write(
                                (1.0 - fy) * ((1.0 - fx) * a[k] + fx * b[k]) + fy * ((1.0 - fx) * cc[k] + fx * d[k]),
                            );
                        }
                    } else if s == sb {
                        here.iter_mut().zip(m.at(y, x)).for_each(|(o, &v)| _ = o.write(v));
                    } else {
                        // The mean over the finer cells inside this one, summed from zero in scan order.
                        let f = m.h.div_ceil(h).max(1);
                        sum.clear();
                        sum.resize(m.c, 0.0f32);
                        let mut n = 0.0f32;
                        for fy in y * f..((y + 1) * f).min(m.h) {
                            for fx in x * f..((x + 1) * f).min(m.w) {
                                sum.iter_mut().zip(m.at(fy, fx)).for_each(|(o, v)| *o += v);
                                n += 1.0;
                            }
                        }
                        here.iter_mut().zip(sum.iter()).for_each(|(o, &v)| _ = o.write(v / n.max(1.0)));
                    }
                }
            }
        },
    );
    // SAFETY: the loop above wrote all h·w·c values: every row, every cell, every tap's
    // channels (each branch writes its whole `here`).
    unsafe { data.set_len(h * w * c) };
    Map { h, w, c, data }
}

impl Backbone for EfficientNetFeatures {
    fn name(&self) -> &str {
        efficientnet::NAME
    }
    fn weights_sha256(&self) -> &str {
        &self.sha256
    }
    fn dim(&self) -> usize {
        TAPS.iter().map(|&t| efficientnet::BLOCKS[t].4).sum()
    }
    fn stride(&self) -> usize {
        efficientnet::geometry_after(BASE_TAP).0
    }
    fn receptive_field(&self) -> usize {
        efficientnet::geometry_after(TAPS[TAPS.len() - 1]).1
    }
    fn features(&self, rgb: &[u8], width: usize, height: usize) -> FeatureGrid {
        let taps = self.net.features_at(&EfficientNetLite0::input(rgb, width, height), &TAPS);
        // Grid of block 2 (stride 4): finer than the paper's needs, so small and far obstacles
        // keep their own cells; deeper taps are upsampled onto it, block 0 averaged into it.
        let stride = self.stride();
        let base = &taps[TAPS.iter().position(|&t| t == BASE_TAP).expect("the base is a tap")];
        let with_strides: Vec<(&Map, usize)> =
            taps.iter().zip(TAPS).map(|(m, t)| (m, efficientnet::geometry_after(t).0)).collect();
        let m = hypercolumn((base.h, base.w), stride, &with_strides);
        taps.into_iter().for_each(Map::recycle);
        // A SAME-padded stride-s stack centres cell j at about s·j + (s − 1)/2.
        FeatureGrid { rows: m.h, cols: m.w, dim: m.c, stride, offset: (stride as f32 - 1.0) / 2.0, data: m.data }
    }
    fn graph(&self) -> Option<NetGraph<'_>> {
        Some(self.graph_of_net())
    }
}

impl EfficientNetFeatures {
    /// The stem and blocks as [`crate::efficientnet::EfficientNetLite0::features_at`] runs
    /// them, then the hypercolumn of [`Backbone::features`].
    fn graph_of_net(&self) -> NetGraph<'_> {
        let net = &self.net;
        let mut ops = vec![Op::Conv { input: 0, conv: net.stem(), act: Activation::Relu6, skip: None }];
        let mut taps = Vec::new();
        for i in 0..=TAPS[TAPS.len() - 1] {
            let b = net.block(i);
            let input = ops.len();
            if let Some(e) = &b.expand {
                ops.push(Op::Conv { input, conv: e, act: Activation::Relu6, skip: None });
            }
            ops.push(Op::Depthwise { input: ops.len(), conv: &b.depthwise, act: Activation::Relu6 });
            ops.push(Op::Conv {
                input: ops.len(),
                conv: &b.project,
                act: Activation::None,
                skip: b.skip.then_some(input),
            });
            if TAPS.contains(&i) {
                taps.push((ops.len(), efficientnet::geometry_after(i).0));
            }
        }
        let stride = self.stride();
        ops.push(Op::Hypercolumn { taps, base_stride: stride });
        use efficientnet::{INPUT_MEAN, INPUT_SCALE};
        NetGraph {
            input_sub: [INPUT_MEAN; 3],
            input_mul: [INPUT_SCALE; 3],
            ops,
            stride,
            offset: (stride as f32 - 1.0) / 2.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backbone::{default_weights, Downscaled};

    #[test]
    fn efficientnet_describes_the_graph_its_cpu_path_runs() {
        let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
        let g = bb.graph().unwrap();
        g.check().unwrap();
        // Stem, then per block an optional expansion, the depthwise and the projection.
        let expansions = (0..=TAPS[3]).filter(|&i| bb.net().block(i).expand.is_some()).count();
        assert_eq!(g.ops.len(), 1 + expansions + 2 * (TAPS[3] + 1) + 1);
        let Some(Op::Hypercolumn { taps, base_stride }) = g.ops.last() else { panic!("{:?}", g.ops.last()) };
        assert_eq!((taps.iter().map(|t| t.1).collect::<Vec<_>>(), *base_stride), (vec![2, 4, 8, 16], bb.stride()));
        // The channels the hypercolumn stacks are the backbone's dimension.
        let channels = |m: usize| match &g.ops[m - 1] {
            Op::Conv { conv, .. } => conv.cout,
            other => panic!("tap {m} is {other:?}"),
        };
        assert_eq!(taps.iter().map(|t| channels(t.0)).sum::<usize>(), bb.dim());
        // A shrunk frame has no description (the GPU path refuses it and the CPU runs it).
        assert!(Downscaled::new(Box::new(bb), 2).graph().is_none());
    }

    /// The hypercolumn as separate maps, the way it was first written: `fine` averaged over
    /// blocks, `coarse` upsampled, concatenated.
    fn reference(base: &Map, sb: usize, fine: &Map, coarse: &Map, sc: usize) -> Map {
        let f = fine.h.div_ceil(base.h).max(1);
        let centre = |j: usize, s: usize| s as f32 * j as f32 + (s as f32 - 1.0) / 2.0;
        let coord =
            |j: usize, n: usize| ((centre(j, sb) - (sc as f32 - 1.0) / 2.0) / sc as f32).clamp(0.0, (n - 1) as f32);
        let mut out = Vec::new();
        for y in 0..base.h {
            for x in 0..base.w {
                let mut p = vec![0.0f32; fine.c];
                let mut n = 0.0f32;
                for fy in y * f..((y + 1) * f).min(fine.h) {
                    for fx in x * f..((x + 1) * f).min(fine.w) {
                        p.iter_mut().zip(fine.at(fy, fx)).for_each(|(d, v)| *d += v);
                        n += 1.0;
                    }
                }
                out.extend(p.iter().map(|d| d / n.max(1.0)));
                out.extend_from_slice(base.at(y, x));
                let (gy, gx) = (coord(y, coarse.h), coord(x, coarse.w));
                let (y0, x0) = (gy.floor() as usize, gx.floor() as usize);
                let (y1, x1) = ((y0 + 1).min(coarse.h - 1), (x0 + 1).min(coarse.w - 1));
                let (fy, fx) = (gy - gy.floor(), gx - gx.floor());
                for k in 0..coarse.c {
                    out.push(
                        (1.0 - fy) * ((1.0 - fx) * coarse.at(y0, x0)[k] + fx * coarse.at(y0, x1)[k])
                            + fy * ((1.0 - fx) * coarse.at(y1, x0)[k] + fx * coarse.at(y1, x1)[k]),
                    );
                }
            }
        }
        Map { h: base.h, w: base.w, c: fine.c + base.c + coarse.c, data: out }
    }

    fn map(h: usize, w: usize, c: usize, seed: f32) -> Map {
        Map { h, w, c, data: (0..h * w * c).map(|i| (i as f32 * 0.618 + seed).sin()).collect() }
    }

    #[test]
    fn the_one_pass_hypercolumn_is_the_reference_bit_for_bit() {
        // Odd sizes: SAME stacks round up, so the finer tap's last block is partial.
        for (h, w) in [(30, 40), (13, 7)] {
            let base = map(h, w, 5, 0.1);
            let fine = map(2 * h - 1, 2 * w, 3, 0.7);
            let coarse = map(h.div_ceil(4), w.div_ceil(4), 4, 1.3);
            let fast = hypercolumn((h, w), 4, &[(&fine, 2), (&base, 4), (&coarse, 16)]);
            let slow = reference(&base, 4, &fine, &coarse, 16);
            assert_eq!((fast.h, fast.w, fast.c), (slow.h, slow.w, slow.c));
            assert!(fast.data.iter().zip(&slow.data).all(|(a, b)| a.to_bits() == b.to_bits()), "{h}x{w}");
        }
    }
}
