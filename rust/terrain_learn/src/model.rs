//! The model file: versioned JSON recording the backbone (name and weights hash), the input
//! normalisation, the recipe (how features become labels), the classes with their costs, the
//! head and the novelty prototypes. Version 1 files (before recipes) load as the paper's
//! per-pixel recipe. Loading
//! checks every dimension and the backbone before anything is returned (never half-loaded);
//! saving writes a temp file and renames it.

use crate::head::{Head, Prior};
use crate::novelty::Novelty;
use crate::recipe::Recipe;
use serde::{Deserialize, Serialize};
use std::path::Path;
use terrain_features::backbone::Backbone;

pub const FORMAT: &str = "terrain_nav model";
/// The share of the taught frames' pixels [`Model::calibrate_untaught`] keeps taught-like.
pub const UNTAUGHT_QUANTILE: f64 = 0.97;
pub const VERSION: u32 = 2;
/// The oldest format version this build reads.
pub const OLDEST_VERSION: u32 = 1;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ClassInfo {
    pub id: u8,
    pub name: String,
    /// Cost in the cost map (costmap_2d scale: 0 free … 100 lethal).
    pub cost: u8,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BackboneInfo {
    pub name: String,
    pub weights_sha256: String,
    pub dim: usize,
    pub stride: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Model {
    pub format: String,
    pub version: u32,
    pub backbone: BackboneInfo,
    pub normalisation: String,
    /// How features become labels (absent in version 1 files: the paper's per-pixel recipe).
    #[serde(default = "Recipe::paper")]
    pub recipe: Recipe,
    pub classes: Vec<ClassInfo>,
    pub head: Head,
    pub novelty: Novelty,
    /// Labelled pixels the head was trained on.
    pub trained_pixels: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error(transparent)]
    Train(#[from] crate::head::TrainError),
    #[error("strokes use class {0}, which has no class entry (name and cost)")]
    UnknownClass(u8),
}

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a terrain_nav model file: {why}")]
    Corrupt { path: String, why: String },
    #[error("{path}: model format version {found}, this build reads versions {OLDEST_VERSION} to {VERSION}")]
    Version { path: String, found: u32 },
    /// Each side: name (weights sha256, features per cell, cell stride).
    #[error("model was trained on backbone {model}, but the loaded backbone is {loaded}")]
    Backbone { model: String, loaded: String },
}

/// The class table makes sense (#39): each id once and neither [`crate::classify::UNKNOWN`]'s 0
/// nor [`crate::classify::UNTAUGHT`]'s 255 (a label image's "unsure" and "untaught"), each cost
/// on the cost map's scale. A duplicate id would give one label two costs, and a cost above 100
/// is no cost a cost map holds (254 and 255 are the cost image's "untaught" and "no cost").
pub fn check_classes(classes: &[ClassInfo]) -> Result<(), String> {
    if let Some(c) = classes.iter().find(|c| c.id == crate::classify::UNKNOWN) {
        return Err(format!("class {:?} has id 0, which label images keep for unsure pixels", c.name));
    }
    if let Some(c) = classes.iter().find(|c| c.id == crate::classify::UNTAUGHT) {
        return Err(format!("class {:?} has id 255, which label images keep for untaught pixels", c.name));
    }
    if let Some(c) = classes.iter().find(|c| c.cost > terrain_core::cost::LETHAL as u8) {
        return Err(format!(
            "class {} ({:?}) has cost {}: costs run from 0 (free) to {} (lethal)",
            c.id,
            c.name,
            c.cost,
            terrain_core::cost::LETHAL
        ));
    }
    if let Some(id) = first_repeat(classes.iter().map(|c| &c.id)) {
        return Err(format!("class id {id} appears twice in the class table"));
    }
    Ok(())
}

/// The first value seen twice.
fn first_repeat<'a, T: Ord + 'a>(values: impl Iterator<Item = &'a T>) -> Option<&'a T> {
    let mut seen = std::collections::BTreeSet::new();
    values.into_iter().find(|v| !seen.insert(*v))
}

/// The default classes of the paper: drivable and obstacle.
pub fn default_classes() -> Vec<ClassInfo> {
    vec![ClassInfo { id: 1, name: "drivable".into(), cost: 0 }, ClassInfo { id: 2, name: "obstacle".into(), cost: 100 }]
}

impl Model {
    pub fn new(
        backbone: &dyn Backbone,
        recipe: Recipe,
        classes: Vec<ClassInfo>,
        head: Head,
        novelty: Novelty,
        trained_pixels: usize,
    ) -> Model {
        Model {
            format: FORMAT.into(),
            version: VERSION,
            backbone: BackboneInfo {
                name: backbone.name().into(),
                weights_sha256: backbone.weights_sha256().into(),
                dim: backbone.dim(),
                stride: backbone.stride(),
            },
            normalisation: "rgb, (x - 127) / 128".into(),
            recipe,
            classes,
            head,
            novelty,
            trained_pixels,
        }
    }

    /// Trains the head (warm-started from `warm`'s when it has the same recipe) and fits
    /// novelty on `samples`, under the recipe of the frames they come from.
    pub fn fit(
        backbone: &dyn Backbone,
        samples: &crate::training_samples::Samples,
        classes: Vec<ClassInfo>,
        warm: Option<&Model>,
    ) -> Result<Model, FitError> {
        let recipe = samples.recipe.clone().unwrap_or_default();
        let warm = warm.filter(|m| m.recipe == recipe);
        let penalty = recipe.penalty(backbone.dim());
        let moments = samples.context_moments();
        let prior = Prior {
            standardise: moments.as_ref().map(|(m, s)| (m.as_slice(), s.as_slice())),
            penalty: penalty.as_deref(),
        };
        let head = Head::train_with(samples, warm.map(|m| &m.head), &recipe.train_options(), &prior)?;
        if let Some(c) = head.classes.iter().find(|c| !classes.iter().any(|k| k.id == **c)) {
            return Err(FitError::UnknownClass(*c));
        }
        let novelty = Novelty::fit(samples, &head);
        Ok(Model::new(backbone, recipe, classes, head, novelty, samples.len()))
    }

    /// Calibrates the untaught threshold on the frames the strokes were painted on: the
    /// [`UNTAUGHT_QUANTILE`] of their pixels' novelty, if above the default. The operator
    /// looked at those frames and stroked what stands for them, so nearly all of each should be
    /// taught-like; what lies beyond what they reach is appearance the strokes never showed.
    /// (Measured on the real-frame yardstick: 0.3–1.8 % of scored pixels untaught, mIoU within
    /// 0.001 of labelling them all; docs/classifier.md.)
    pub fn calibrate_untaught(&mut self, taught: &[&crate::FrameFeatures]) {
        let labels: Vec<crate::LabelImage> =
            taught.iter().map(|f| crate::classify::classify(self, f, crate::classify::Abstain::default())).collect();
        self.calibrate_untaught_on(&labels.iter().collect::<Vec<_>>());
    }

    /// [`Self::calibrate_untaught`] from the taught frames' labels by this model, as they
    /// come with every pixel given a class (for a caller that needs those labels too).
    pub fn calibrate_untaught_on(&mut self, taught: &[&crate::LabelImage]) {
        let mut novelty: Vec<f32> =
            taught.iter().flat_map(|l| l.novelty.iter().copied()).filter(|v| v.is_finite()).collect();
        if novelty.is_empty() {
            return;
        }
        let at = ((novelty.len() - 1) as f64 * UNTAUGHT_QUANTILE) as usize;
        let (_, &mut q, _) = novelty.select_nth_unstable_by(at, f32::total_cmp);
        self.novelty.untaught = q.max(crate::classify::DEFAULT_UNTAUGHT_NOVELTY);
    }

    pub fn class(&self, id: u8) -> Option<&ClassInfo> {
        self.classes.iter().find(|c| c.id == id)
    }

    /// Whether `backbone` is the one this model was trained on.
    pub fn check_backbone(&self, backbone: &dyn Backbone) -> Result<(), ModelError> {
        let same = self.backbone.name == backbone.name() && self.backbone.weights_sha256 == backbone.weights_sha256();
        if !same || self.backbone.dim != backbone.dim() || self.backbone.stride != backbone.stride() {
            let b = &self.backbone;
            return Err(ModelError::Backbone {
                model: format!(
                    "{} (weights sha256 {}, {} features every {} px)",
                    b.name, b.weights_sha256, b.dim, b.stride
                ),
                loaded: format!(
                    "{} (weights sha256 {}, {} features every {} px)",
                    backbone.name(),
                    backbone.weights_sha256(),
                    backbone.dim(),
                    backbone.stride()
                ),
            });
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), String> {
        self.recipe.validate()?;
        let (d, k) = (self.recipe.dim(self.backbone.dim), self.head.classes.len());
        if self.format != FORMAT {
            return Err(format!("format is {:?}", self.format));
        }
        if self.head.mean.len() != d || self.head.std.len() != d {
            return Err(format!(
                "head standardisation has {} / {} values for {d}-dimensional features",
                self.head.mean.len(),
                self.head.std.len()
            ));
        }
        if k == 0 {
            return Err("head has no classes".into());
        }
        if self.head.weights.len() != k || self.head.bias.len() != k || self.head.weights.iter().any(|w| w.len() != d) {
            return Err("head weights do not match its classes and dimension".into());
        }
        if self.head.std.iter().any(|s| !(s.is_finite() && *s > 0.0))
            || self.head.weights.iter().flatten().chain(&self.head.bias).any(|v| !v.is_finite())
        {
            return Err("head holds non-finite values".into());
        }
        if self.novelty.prototypes.iter().any(|p| p.len() != d)
            || self.novelty.scale.is_nan()
            || self.novelty.scale <= 0.0
            || self.novelty.untaught.is_nan()
            || self.novelty.untaught <= 0.0
        {
            return Err("novelty prototypes do not match the feature dimension, or its scale or untaught threshold is not a positive number".into());
        }
        for c in &self.head.classes {
            if self.class(*c).is_none() {
                return Err(format!("head class {c} has no class entry"));
            }
        }
        check_classes(&self.classes)?;
        if let Some(c) = first_repeat(self.head.classes.iter()) {
            return Err(format!("head class {c} appears twice"));
        }
        Ok(())
    }

    /// Bytes of the model file.
    pub fn to_bytes(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("model serialises")
    }

    /// Parses and validates a model file's bytes (what a model push carries).
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Model, ModelError> {
        let corrupt = |why: String| ModelError::Corrupt { path: origin.into(), why };
        let v: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| corrupt(e.to_string()))?;
        if v.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(corrupt("no \"format\": \"terrain_nav model\" field".into()));
        }
        let version = v.get("version").and_then(|x| x.as_u64()).unwrap_or(0) as u32;
        if !(OLDEST_VERSION..=VERSION).contains(&version) {
            return Err(ModelError::Version { path: origin.into(), found: version });
        }
        let m: Model = serde_json::from_value(v).map_err(|e| corrupt(e.to_string()))?;
        m.validate().map_err(corrupt)?;
        Ok(m)
    }

    pub fn load(path: &Path) -> Result<Model, ModelError> {
        let bytes =
            std::fs::read(path).map_err(|source| ModelError::Io { path: path.display().to_string(), source })?;
        Model::from_bytes(&bytes, &path.display().to_string())
    }

    /// Writes the model atomically (`terrain_core::atomic`): a node loading it, or a push
    /// replacing it, never sees half a file.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let io = |source| ModelError::Io { path: path.display().to_string(), source };
        terrain_core::atomic::write_atomic(path, &self.to_bytes()).map_err(io)
    }
}
