//! Backbones behind one trait: a frozen ImageNet ConvNet run fully convolutionally over the
//! whole frame, giving a grid of feature vectors (no per-patch loop).

use crate::efficientnet::{self, EfficientNetLite0};
use crate::ops::Map;
use crate::weights;
use rayon::prelude::*;
use std::path::Path;

pub use crate::contract::{Backbone, BackboneError, FeatureGrid};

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
    let mut out = Map::zeros(h, w, c);
    out.data.par_chunks_mut(w * c).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            let mut dst = &mut row[x * c..(x + 1) * c];
            for (&(m, s), axes) in taps.iter().zip(&coarse) {
                let (here, rest) = dst.split_at_mut(m.c);
                dst = rest;
                if let Some((cols, rows)) = axes {
                    let ((x0, x1, fx), (y0, y1, fy)) = (cols[x], rows[y]);
                    let (a, b, cc, d) = (m.at(y0, x0), m.at(y0, x1), m.at(y1, x0), m.at(y1, x1));
                    for (k, o) in here.iter_mut().enumerate() {
                        *o = (1.0 - fy) * ((1.0 - fx) * a[k] + fx * b[k]) + fy * ((1.0 - fx) * cc[k] + fx * d[k]);
                    }
                } else if s == sb {
                    here.copy_from_slice(m.at(y, x));
                } else {
                    let f = m.h.div_ceil(h).max(1);
                    let mut n = 0.0f32;
                    for fy in y * f..((y + 1) * f).min(m.h) {
                        for fx in x * f..((x + 1) * f).min(m.w) {
                            here.iter_mut().zip(m.at(fy, fx)).for_each(|(o, v)| *o += v);
                            n += 1.0;
                        }
                    }
                    here.iter_mut().for_each(|o| *o /= n.max(1.0));
                }
            }
        }
    });
    out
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
        // A SAME-padded stride-s stack centres cell j at about s·j + (s − 1)/2.
        FeatureGrid { rows: m.h, cols: m.w, dim: m.c, stride, offset: (stride as f32 - 1.0) / 2.0, data: m.data }
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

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
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// A backbone by name with its weights file. "paper" needs a file of trained `paper` weights
/// (see [`crate::paper`]); without one it is an error, never random weights passed off as
/// pretrained. `<name>/<n>` (n from 2 to 8) is `<name>` on the frame shrunk n times
/// ([`Downscaled`]), with `<name>`'s weights.
pub fn by_name(name: &str, weights: &Path) -> Result<Box<dyn Backbone>, BackboneError> {
    if let Some((inner, factor)) = name.rsplit_once('/') {
        let factor = factor
            .parse::<usize>()
            .ok()
            .filter(|f| (2..=MAX_DOWNSCALE).contains(f))
            .ok_or_else(|| BackboneError::Unknown(name.into()))?;
        return Ok(Box::new(Downscaled::new(by_name(inner, weights)?, factor)));
    }
    match name {
        "efficientnet-lite0" => Ok(Box::new(EfficientNetFeatures::load(weights)?)),
        "paper" => Ok(Box::new(crate::paper::PaperFeatures::load(weights)?)),
        other => Err(BackboneError::Unknown(other.into())),
    }
}

/// The largest `<name>/<n>` shrink factor: beyond it a 640×480 frame is smaller than the
/// networks' receptive fields.
pub const MAX_DOWNSCALE: usize = 8;

/// The shipped default weights' file name (stem + blocks 0-7) in [`models_dir`].
pub const DEFAULT_WEIGHTS_FILE: &str = "efficientnet-lite0-blocks8.safetensors";

/// The environment variable naming the folder of the shipped weights, for installs that keep
/// them elsewhere.
pub const MODELS_ENV: &str = "TERRAIN_NAV_MODELS";

/// Where the shipped weights are, looked up at run time (not fixed when compiled, so an
/// installed node does not read the build machine's checkout): [`MODELS_ENV`] if set; else
/// `<prefix>/share/terrain_nav/models` for a node installed by catkin as
/// `<prefix>/lib/terrain_nav/<node>`, if the weights are there; else the checkout's `models/`.
pub fn models_dir() -> std::path::PathBuf {
    models_dir_from(std::env::var_os(MODELS_ENV), std::env::current_exe().ok())
}

fn models_dir_from(env: Option<std::ffi::OsString>, exe: Option<std::path::PathBuf>) -> std::path::PathBuf {
    if let Some(dir) = env.filter(|d| !d.is_empty()) {
        return dir.into();
    }
    let installed = exe
        .as_deref()
        .and_then(|e| e.parent()?.parent()?.parent().map(|prefix| prefix.join("share/terrain_nav/models")))
        .filter(|d| d.join(DEFAULT_WEIGHTS_FILE).is_file());
    installed.unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models"))
}

/// The shipped default weights (stem + blocks 0-7).
pub fn default_weights() -> std::path::PathBuf {
    models_dir().join(DEFAULT_WEIGHTS_FILE)
}

/// The shipped weights of the backbone `name` (a `<name>/<n>` uses `<name>`'s):
/// EfficientNet-Lite0's, or for `paper` the conv layers distilled from it (`models/paper-distilled.safetensors`, see models/README.md).
pub fn default_weights_for(name: &str) -> std::path::PathBuf {
    match name.split('/').next().unwrap_or(name) {
        "paper" => default_weights().with_file_name("paper-distilled.safetensors"),
        _ => default_weights(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_models_folder_is_found_at_run_time() {
        let checkout = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
        assert_eq!(models_dir_from(Some("/opt/w".into()), None), Path::new("/opt/w"), "the variable wins");
        assert_eq!(models_dir_from(Some("".into()), None), checkout, "an empty variable is unset");
        // An installed node: <prefix>/lib/terrain_nav/<node> with <prefix>/share/terrain_nav/models.
        let prefix = std::env::temp_dir().join(format!("terrain_models_{}", std::process::id()));
        let share = prefix.join("share/terrain_nav/models");
        let exe = prefix.join("lib/terrain_nav/terrain_classifier");
        assert_eq!(models_dir_from(None, Some(exe.clone())), checkout, "nothing installed there yet");
        std::fs::create_dir_all(&share).unwrap();
        std::fs::write(share.join(DEFAULT_WEIGHTS_FILE), b"w").unwrap();
        assert_eq!(models_dir_from(None, Some(exe)), share);
        std::fs::remove_dir_all(&prefix).ok();
        assert!(default_weights().is_file(), "{}", default_weights().display());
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
        fn as_any(&self) -> &dyn std::any::Any {
            self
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
        assert!(by_name("efficientnet-lite0/9", Path::new("/none"))
            .err()
            .unwrap()
            .to_string()
            .contains("unknown backbone \"efficientnet-lite0/9\""));
        assert!(by_name("efficientnet-lite0/x", Path::new("/none")).is_err());
        assert_eq!(default_weights_for("paper/2"), default_weights_for("paper"));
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
