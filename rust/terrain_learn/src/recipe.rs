//! How a model turns backbone features into labels, recorded in the model file so the robot
//! labels exactly as the laptop trained:
//!
//! - [`Recipe::Pixels`], the paper's: the head on the backbone feature at every pixel
//!   (bilinear between cells). Models of format version 1 are this.
//! - [`Recipe::Regions`], the default: the frame cut into SLIC superpixels; each segment
//!   described by its pooled ConvNet features, its colour and texture and its height in the
//!   view; strokes grown to the segments they lie in; labels smoothed between touching segments
//!   of like colour. Measured on real frames (`terrain_nav yardstick`, docs/classifier.md), it is what makes
//!   a few strokes label real terrain well.

use crate::superpixels::SlicParams;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Recipe {
    Pixels,
    Regions(RegionRecipe),
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionRecipe {
    pub slic: SlicParams,
    /// The prior that drivable ground lies low in the view: the head's L2 penalty on the
    /// segment's row is divided by this squared, so the row weighs like this many features.
    pub position_weight: f32,
    /// Strength of the smoothing between touching segments (0: none) and the CIELAB distance
    /// at which two segments' colours count as unlike.
    pub smoothing: f32,
    pub smoothing_colour: f32,
    /// How alike two touching segments' standardised ConvNet descriptors must be for labels to
    /// pass between them (mean squared difference per value; 0: colour alone decides).
    pub feature_scale: f32,
    /// Strokes spread over the stroked frame's graph of alike segments; a segment the spread
    /// reaches with at least this probability of one class trains the head as that class
    /// (1: strokes grow only into the segments they touch).
    pub spread_confidence: f32,
    /// The head's L2 penalty (per unit of sample weight) and L-BFGS iterations at most.
    pub l2: f32,
    pub iterations: usize,
}

impl Default for RegionRecipe {
    fn default() -> Self {
        RegionRecipe {
            slic: SlicParams { segments: 2000, compactness: 5.0, ..SlicParams::default() },
            position_weight: 15.0,
            smoothing: 30.0,
            smoothing_colour: 10.0,
            feature_scale: 0.25,
            spread_confidence: 0.8,
            l2: 1e-2,
            iterations: 50,
        }
    }
}

/// Colour and texture values per segment: mean and spread of L, a, b and of the lightness
/// gradient.
pub const COLOUR_DIM: usize = 8;

impl Default for Recipe {
    fn default() -> Self {
        Recipe::Regions(RegionRecipe::default())
    }
}

impl Recipe {
    /// What a version-1 model file (no recipe recorded) was trained with.
    pub fn paper() -> Recipe {
        Recipe::Pixels
    }

    /// The head's input dimension on a backbone of `backbone_dim` features.
    pub fn dim(&self, backbone_dim: usize) -> usize {
        match self {
            Recipe::Pixels => backbone_dim,
            Recipe::Regions(_) => backbone_dim + COLOUR_DIM + 1,
        }
    }

    /// Per-feature multipliers of the head's L2 penalty (`None`: all 1).
    pub fn penalty(&self, backbone_dim: usize) -> Option<Vec<f32>> {
        match self {
            Recipe::Pixels => None,
            Recipe::Regions(r) => {
                let mut p = vec![1.0f32; self.dim(backbone_dim)];
                *p.last_mut().expect("the row is the last value") =
                    1.0 / (r.position_weight * r.position_weight).max(1e-6);
                Some(p)
            }
        }
    }

    /// How the head trains under this recipe.
    pub fn train_options(&self) -> crate::train_options::TrainOptions {
        match self {
            Recipe::Pixels => crate::train_options::TrainOptions::default(),
            Recipe::Regions(r) => crate::train_options::TrainOptions { iterations: r.iterations, l2: r.l2 },
        }
    }

    /// `pixels`, `regions`, or `regions:` with values changed, e.g.
    /// `regions:segments=1500:spread=1` (keys: segments, compactness, slic_iterations,
    /// work_width, position, smoothing, colour, features, spread, l2, iterations).
    pub fn by_name(name: &str) -> Result<Recipe, String> {
        let (base, changes) = name.split_once(':').unwrap_or((name, ""));
        match base {
            "pixels" | "paper" if changes.is_empty() => return Ok(Recipe::Pixels),
            "regions" => {}
            other => {
                return Err(format!(
                    "unknown recipe {other:?} (regions: superpixels, the default; pixels: the paper's per-pixel head)"
                ))
            }
        }
        let mut r = RegionRecipe::default();
        for kv in changes.split(':').filter(|s| !s.is_empty()) {
            let (k, v) = kv.split_once('=').ok_or_else(|| format!("recipe change {kv:?} is not key=value"))?;
            let v: f64 = v.parse().map_err(|_| format!("recipe value {v:?} of {k} is not a number"))?;
            match k {
                "segments" => r.slic.segments = v as usize,
                "compactness" => r.slic.compactness = v as f32,
                "slic_iterations" => r.slic.iterations = v as usize,
                "work_width" => r.slic.work_width = v as usize,
                "position" => r.position_weight = v as f32,
                "smoothing" => r.smoothing = v as f32,
                "colour" => r.smoothing_colour = v as f32,
                "features" => r.feature_scale = v as f32,
                "spread" => r.spread_confidence = v as f32,
                "l2" => r.l2 = v as f32,
                "iterations" => r.iterations = v as usize,
                other => return Err(format!("unknown recipe key {other:?}")),
            }
        }
        let r = Recipe::Regions(r);
        r.validate()?;
        Ok(r)
    }

    pub fn name(&self) -> &'static str {
        match self {
            Recipe::Pixels => "pixels",
            Recipe::Regions(_) => "regions",
        }
    }

    /// Whether the values make sense (a model file's recipe is checked before it is used).
    pub fn validate(&self) -> Result<(), String> {
        if let Recipe::Regions(r) = self {
            let s = &r.slic;
            if !(1..=100_000).contains(&s.segments)
                || !(1..=100).contains(&s.iterations)
                || !(8..=10_000).contains(&s.work_width)
            {
                return Err(format!("recipe's superpixels out of range: {s:?}"));
            }
            let finite_pos = |v: f32| v.is_finite() && v > 0.0;
            let weights = [s.compactness, r.position_weight, r.smoothing_colour, r.l2];
            let at_least_0 = [r.smoothing, r.feature_scale];
            let sure = r.spread_confidence.is_finite() && (0.5..=1.0).contains(&r.spread_confidence);
            if !weights.iter().all(|&v| finite_pos(v))
                || !at_least_0.iter().all(|v| v.is_finite() && *v >= 0.0)
                || !sure
                || !(1..=1000).contains(&r.iterations)
            {
                return Err(format!("recipe's weights must be finite and positive: {r:?}"));
            }
        }
        Ok(())
    }
}
