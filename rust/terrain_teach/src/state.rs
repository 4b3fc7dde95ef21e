//! What the teaching page works on: recent frames (live, or loaded from a bag or a folder),
//! the strokes painted on them, the classes, and the model trained from all strokes so far —
//! the paper's "a few strokes on one or a few images".

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use terrain_core::atomic::save_png_atomic;
use terrain_features::backbone::Backbone;
use terrain_learn::classify::{classify, overlay, Abstain, LabelImage};
use terrain_learn::model::{ClassInfo, Model};
use terrain_learn::suggest::Looked;
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};

/// Live frames kept when not paused; frames with strokes are always kept.
pub const LIVE_FRAMES: usize = 6;
/// Stroked pixels used per class per frame.
const SAMPLES_PER_CLASS: usize = 5000;
/// Strokes the self-check leaves out at most (the largest): it trains once per stroke.
pub const SELF_CHECK_STROKES: usize = 24;

pub struct Frame {
    pub id: u32,
    /// Where it came from: "live 1700000002.000", "bag … #20", "folder x.png".
    pub source: String,
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// Class id per pixel, 0 unpainted.
    pub strokes: Option<Vec<u8>>,
    /// The frame described under the page's recipe (computed on first use).
    features: Option<FrameFeatures>,
    labels: Option<(String, LabelImage)>,
    /// Its pixels of a kind no stroke touched, labelled drivable (`terrain_learn::kinds`), under
    /// the model version named: cached as the labels are, cleared when the strokes change
    /// (`None` inside for a frame nobody painted, or the pixels recipe).
    unpainted: Option<(String, Option<Vec<bool>>)>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TeachError {
    #[error("no frame {0}")]
    NoFrame(u32),
    #[error("strokes are {got} bytes; frame {id} needs {need} (one class id per pixel)")]
    StrokeSize { id: u32, got: usize, need: usize },
    #[error("strokes use class {0}, which is not one of the classes")]
    UnknownClass(u8),
    #[error("nothing to train on: paint strokes of at least two classes")]
    NoStrokes,
    #[error("no model yet: train first")]
    NoModel,
    #[error("training failed: {0}")]
    Fit(String),
    #[error("{0:?} is not a usable name (letters, digits, '-', '_', up to 64)")]
    BadName(String),
    #[error("class {0:?}: {1}")]
    BadClass(String, String),
    #[error("{0}")]
    Io(String),
}

#[derive(Debug)]
pub struct TrainReport {
    pub ms: f64,
    pub pixels: usize,
    pub frames: usize,
    pub version: String,
}

pub struct TeachState {
    backbone: Box<dyn Backbone>,
    /// How strokes and features become labels (the regions recipe unless told otherwise).
    pub recipe: Recipe,
    frames: Vec<Frame>,
    next_id: u32,
    pub classes: Vec<ClassInfo>,
    pub model: Option<(String, Model)>,
    pub paused: bool,
    /// What the robot's classifier last said it runs (its `~model_info`).
    pub robot: Option<String>,
    store: PathBuf,
}

/// Model versions as the classifier reports them: the first 16 hex of the file's sha256.
pub fn version_of(bytes: &[u8]) -> String {
    terrain_features::weights::sha256_hex(bytes)[..16].to_string()
}

fn valid_name(name: &str) -> Result<(), TeachError> {
    let ok =
        !name.is_empty() && name.len() <= 64 && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(TeachError::BadName(name.into()))
    }
}

/// `terrain_core`'s atomic write, its error as the teaching page reports I/O.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TeachError> {
    terrain_core::atomic::write_atomic(path, bytes).map_err(|e| TeachError::Io(e.to_string()))
}

impl TeachState {
    /// `store`: where label sets and models are saved by name.
    pub fn new(backbone: Box<dyn Backbone>, store: PathBuf) -> TeachState {
        TeachState {
            backbone,
            recipe: Recipe::default(),
            frames: Vec::new(),
            next_id: 1,
            classes: terrain_learn::model::default_classes(),
            model: None,
            paused: false,
            robot: None,
            store,
        }
    }

    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    pub fn frame(&self, id: u32) -> Result<&Frame, TeachError> {
        self.frames.iter().find(|f| f.id == id).ok_or(TeachError::NoFrame(id))
    }

    fn frame_mut(&mut self, id: u32) -> Result<&mut Frame, TeachError> {
        self.frames.iter_mut().find(|f| f.id == id).ok_or(TeachError::NoFrame(id))
    }

    /// Adds a frame; a live one is dropped while paused, and the oldest unpainted live frames
    /// make room. Returns its id.
    pub fn add_frame(&mut self, rgb: Vec<u8>, width: usize, height: usize, source: String, live: bool) -> Option<u32> {
        if live && self.paused {
            return None;
        }
        let id = self.next_id;
        self.next_id += 1;
        self.frames.push(Frame {
            id,
            source,
            width,
            height,
            rgb,
            strokes: None,
            features: None,
            labels: None,
            unpainted: None,
        });
        if live {
            while self.frames.iter().filter(|f| f.strokes.is_none() && f.source.starts_with("live")).count()
                > LIVE_FRAMES
            {
                let oldest =
                    self.frames.iter().position(|f| f.strokes.is_none() && f.source.starts_with("live")).unwrap();
                self.frames.remove(oldest);
            }
        }
        Some(id)
    }

    /// Replaces a frame's strokes (class id per pixel, 0 none), checked against its size and the classes.
    pub fn set_strokes(&mut self, id: u32, mask: Vec<u8>) -> Result<usize, TeachError> {
        let ids: Vec<u8> = self.classes.iter().map(|c| c.id).collect();
        if let Some(&bad) = mask.iter().find(|&&c| c != 0 && !ids.contains(&c)) {
            return Err(TeachError::UnknownClass(bad));
        }
        let f = self.frame_mut(id)?;
        if mask.len() != f.width * f.height {
            return Err(TeachError::StrokeSize { id, got: mask.len(), need: f.width * f.height });
        }
        let painted = mask.iter().filter(|&&c| c != 0).count();
        f.strokes = (painted > 0).then_some(mask);
        f.unpainted = None;
        Ok(painted)
    }

    /// Adds a class of the user's (or renames one), with its cost on costmap_2d's 0..100 scale.
    pub fn set_class(&mut self, id: u8, name: &str, cost: u8) -> Result<(), TeachError> {
        if id == 0 || cost > 100 || name.is_empty() || name.len() > 32 {
            return Err(TeachError::BadClass(
                name.into(),
                "ids are 1..255, costs 0..100, names 1..32 characters".into(),
            ));
        }
        match self.classes.iter_mut().find(|c| c.id == id) {
            Some(c) => {
                c.name = name.into();
                c.cost = cost;
            }
            None => self.classes.push(ClassInfo { id, name: name.into(), cost }),
        }
        Ok(())
    }

    fn features<'f>(backbone: &dyn Backbone, recipe: &Recipe, f: &'f mut Frame) -> &'f FrameFeatures {
        if f.features.as_ref().is_none_or(|x| x.recipe() != *recipe) {
            f.features = Some(FrameFeatures::describe(backbone, recipe, &f.rgb, f.width, f.height));
        }
        f.features.as_ref().expect("described above")
    }

    /// Trains a model on the strokes of every frame (warm-started from the current model).
    pub fn train(&mut self) -> Result<TrainReport, TeachError> {
        let t0 = Instant::now();
        let mut samples = Samples::default();
        let mut frames = 0;
        let backbone = self.backbone.as_ref();
        for f in self.frames.iter_mut().filter(|f| f.strokes.is_some()) {
            let strokes = f.strokes.clone().unwrap_or_default();
            samples.add_frame(Self::features(backbone, &self.recipe, f), &strokes, SAMPLES_PER_CLASS);
            frames += 1;
        }
        let distinct: std::collections::BTreeSet<u8> = samples.labels.iter().copied().collect();
        if distinct.len() < 2 {
            return Err(TeachError::NoStrokes);
        }
        let warm =
            self.model.as_ref().map(|(_, m)| m).filter(|m| {
                m.head.classes.iter().all(|c| distinct.contains(c)) && m.head.classes.len() == distinct.len()
            });
        let mut model =
            Model::fit(backbone, &samples, self.classes.clone(), warm).map_err(|e| TeachError::Fit(e.to_string()))?;
        let taught: Vec<&FrameFeatures> =
            self.frames.iter().filter(|f| f.strokes.is_some()).filter_map(|f| f.features.as_ref()).collect();
        model.calibrate_untaught(&taught);
        let version = version_of(&model.to_bytes());
        let report = TrainReport {
            ms: t0.elapsed().as_secs_f64() * 1e3,
            pixels: samples.len(),
            frames,
            version: version.clone(),
        };
        self.model = Some((version, model));
        Ok(report)
    }

    /// The current model's labels of a frame (cached per model version).
    pub fn labels(&mut self, id: u32) -> Result<&LabelImage, TeachError> {
        let (version, model) = self.model.as_ref().ok_or(TeachError::NoModel)?;
        let backbone = self.backbone.as_ref();
        let f = self.frames.iter_mut().find(|f| f.id == id).ok_or(TeachError::NoFrame(id))?;
        if f.labels.as_ref().is_none_or(|(v, _)| v != version) {
            let labels = classify(model, Self::features(backbone, &model.recipe, f), Abstain::of(model));
            f.labels = Some((version.clone(), labels));
        }
        Ok(&f.labels.as_ref().unwrap().1)
    }

    /// The current model's unpainted pixels of a frame (cached per model version and strokes):
    /// what the suggestions box and the self-check counts.
    fn unpainted(&mut self, id: u32) -> Result<Option<&[bool]>, TeachError> {
        self.labels(id)?; // and its features, under the model's recipe
        let (version, model) = self.model.as_ref().ok_or(TeachError::NoModel)?;
        let f = self.frames.iter_mut().find(|f| f.id == id).ok_or(TeachError::NoFrame(id))?;
        if f.unpainted.as_ref().is_none_or(|(v, _)| v != version) {
            let labels = &f.labels.as_ref().expect("labelled above").1;
            let mask = match (f.features.as_ref(), f.strokes.as_deref()) {
                (Some(features), Some(strokes)) => terrain_learn::kinds::unpainted(model, features, labels, strokes),
                _ => None,
            };
            f.unpainted = Some((version.clone(), mask));
        }
        Ok(f.unpainted.as_ref().expect("set above").1.as_deref())
    }

    /// Where to paint next: the `top` regions, over every frame, the current model has never
    /// seen the like of, calls drivable on a painted frame though no stroke touched their kind
    /// (`terrain_learn::kinds`), or cannot decide (`terrain_learn::suggest`), best first, as
    /// `[{frame, why, share, bbox: [x0, y0, x1, y1], centre: [x, y]}]`.
    pub fn suggestions(&mut self, top: usize) -> Result<serde_json::Value, TeachError> {
        let ids: Vec<u32> = self.frames.iter().map(|f| f.id).collect();
        for &id in &ids {
            self.unpainted(id)?; // labelled now, or already for this model and these strokes
        }
        let labels: Vec<&LabelImage> =
            self.frames.iter().map(|f| &f.labels.as_ref().expect("just labelled").1).collect();
        let looked: Vec<Looked> = self
            .frames
            .iter()
            .zip(&labels)
            .map(|(f, &labels)| Looked { labels, unpainted: f.unpainted.as_ref().and_then(|(_, u)| u.as_deref()) })
            .collect();
        let params = terrain_learn::suggest::SuggestParams { top, ..Default::default() };
        let ranked = terrain_learn::suggest::suggest(&looked, &params);
        let list: Vec<serde_json::Value> = ranked
            .iter()
            .map(|s| {
                let l = &labels[s.frame];
                serde_json::json!({
                    "frame": ids[s.frame],
                    "why": s.why.name(),
                    "share": s.pixels as f64 / (l.width * l.height) as f64,
                    "bbox": [s.bbox.0, s.bbox.1, s.bbox.2, s.bbox.3],
                    "centre": [s.centre.0, s.centre.1],
                })
            })
            .collect();
        Ok(serde_json::Value::Array(list))
    }

    /// The self-check before a push (`terrain_learn::self_check`): every stroke of every painted
    /// frame left out in turn (the largest [`SELF_CHECK_STROKES`]), a model trained on the rest
    /// labelling it; and how much of each class on those frames lies within its strokes'
    /// spread; and the share of them of a kind no stroke touched, labelled drivable
    /// (`terrain_learn::kinds`). As `{expected_accuracy, classes: [{id, name, strokes, checked,
    /// accuracy, coverage}], unpainted, warnings: [..]}`.
    pub fn self_check(&mut self) -> Result<serde_json::Value, TeachError> {
        use terrain_learn::self_check::{coverage, coverage_warnings, leave_one_stroke_out, WARN_BELOW};
        let model = self.model.as_ref().map(|(_, m)| m.clone()).ok_or(TeachError::NoModel)?;
        let backbone = self.backbone.as_ref();
        for f in self.frames.iter_mut().filter(|f| f.strokes.is_some()) {
            Self::features(backbone, &model.recipe, f);
        }
        let painted: Vec<(&FrameFeatures, &[u8])> =
            self.frames.iter().filter_map(|f| Some((f.features.as_ref()?, f.strokes.as_deref()?))).collect();
        let check =
            leave_one_stroke_out(backbone, &painted, &model.classes, SAMPLES_PER_CLASS, SELF_CHECK_STROKES, |_, _| {})
                .map_err(|e| TeachError::Fit(e.to_string()))?;
        let labels: Vec<LabelImage> = painted.iter().map(|(f, _)| classify(&model, f, Abstain::default())).collect();
        let cov = coverage(&model, &labels.iter().collect::<Vec<_>>());
        let name = |id: u8| model.class(id).map_or(format!("class {id}"), |c| c.name.clone());
        let classes: Vec<serde_json::Value> = check
            .classes
            .iter()
            .map(|c| {
                serde_json::json!({
                    "id": c.class,
                    "name": name(c.class),
                    "strokes": c.strokes,
                    "checked": c.checked,
                    "accuracy": c.accuracy,
                    "coverage": cov.iter().find(|k| k.class == c.class).map(|k| k.share()),
                })
            })
            .collect();
        let warnings: Vec<String> = check
            .warnings(&model.classes, WARN_BELOW)
            .into_iter()
            .chain(coverage_warnings(&cov, &model.classes))
            .collect();
        // The same unpainted pixels the suggestions box (cached per model version and strokes).
        let painted_ids: Vec<u32> = self.frames.iter().filter(|f| f.strokes.is_some()).map(|f| f.id).collect();
        for id in painted_ids {
            self.unpainted(id)?;
        }
        let masks: Vec<&[bool]> = self
            .frames
            .iter()
            .filter(|f| f.strokes.is_some())
            .filter_map(|f| f.unpainted.as_ref()?.1.as_deref())
            .collect();
        let unpainted = terrain_learn::kinds::share_of(&masks);
        Ok(serde_json::json!({
            "expected_accuracy": check.expected_accuracy(),
            "classes": classes,
            "unpainted": unpainted,
            "warnings": warnings
        }))
    }

    /// The overlay of a frame (green free, red costly, violet untaught) under the current model, as RGB.
    pub fn overlay(&mut self, id: u32) -> Result<(usize, usize, Vec<u8>), TeachError> {
        let labels = self.labels(id)?.clone();
        let f = self.frame(id)?;
        let model = &self.model.as_ref().unwrap().1;
        Ok((f.width, f.height, overlay(&f.rgb, &labels, model)))
    }

    /// Per-class probabilities and novelty at pixel (x, y).
    pub fn probe(&mut self, id: u32, x: usize, y: usize) -> Result<serde_json::Value, TeachError> {
        let labels = self.labels(id)?;
        if x >= labels.width || y >= labels.height {
            return Err(TeachError::Io(format!("pixel ({x}, {y}) is outside the frame")));
        }
        let k = y * labels.width + x;
        let (label, novelty) = (labels.label[k], labels.novelty[k]);
        let p: Vec<f32> = labels.probabilities.iter().map(|p| p[k]).collect();
        let model = &self.model.as_ref().unwrap().1;
        let probs: Vec<serde_json::Value> = model
            .head
            .classes
            .iter()
            .zip(p)
            .map(|(c, p)| serde_json::json!({ "id": c, "name": model.class(*c).map_or("?", |i| i.name.as_str()), "p": p }))
            .collect();
        Ok(serde_json::json!({
            "x": x,
            "y": y,
            "label": label,
            "novelty": novelty,
            "untaught": label == terrain_learn::classify::UNTAUGHT,
            "untaught_above": model.novelty.untaught,
            "probabilities": probs,
        }))
    }

    pub fn model_bytes(&self) -> Result<(String, Vec<u8>), TeachError> {
        let (v, m) = self.model.as_ref().ok_or(TeachError::NoModel)?;
        Ok((v.clone(), m.to_bytes()))
    }

    /// Saves the label set (classes, and each stroked frame with its pixels and strokes) and
    /// the model, if any, under `name`.
    pub fn save(&self, name: &str) -> Result<PathBuf, TeachError> {
        valid_name(name)?;
        let dir = self.store.join(name);
        std::fs::create_dir_all(&dir).map_err(|e| TeachError::Io(format!("{}: {e}", dir.display())))?;
        let mut frames = Vec::new();
        let io = |e: std::io::Error| TeachError::Io(e.to_string());
        for f in self.frames.iter().filter(|f| f.strokes.is_some()) {
            let (w, h) = (f.width as u32, f.height as u32);
            save_png_atomic(
                &image::RgbImage::from_raw(w, h, f.rgb.clone()).expect("frame size"),
                &dir.join(format!("frame_{}.png", f.id)),
            )
            .map_err(io)?;
            save_png_atomic(
                &image::GrayImage::from_raw(w, h, f.strokes.clone().unwrap()).expect("stroke size"),
                &dir.join(format!("frame_{}_strokes.png", f.id)),
            )
            .map_err(io)?;
            frames.push(serde_json::json!({ "id": f.id, "source": f.source }));
        }
        let classes: Vec<serde_json::Value> =
            self.classes.iter().map(|c| serde_json::json!({ "id": c.id, "name": c.name, "cost": c.cost })).collect();
        let set = serde_json::json!({ "format": "terrain_nav label set", "version": 1, "classes": classes, "frames": frames, "model": self.model.as_ref().map(|(v, _)| v) });
        if let Some((_, model)) = &self.model {
            model.save(&dir.join("model.json")).map_err(|e| TeachError::Io(e.to_string()))?;
        }
        write_atomic(&dir.join("labels.json"), serde_json::to_string_pretty(&set).unwrap().as_bytes())?;
        Ok(dir)
    }

    /// Loads a saved label set: its classes, its stroked frames (added to the frames), its model.
    pub fn load(&mut self, name: &str) -> Result<usize, TeachError> {
        valid_name(name)?;
        let dir = self.store.join(name);
        let io = |e: &dyn std::fmt::Display| TeachError::Io(format!("label set {name:?}: {e}"));
        let set: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("labels.json")).map_err(|e| io(&e))?).map_err(|e| io(&e))?;
        if set["format"] != "terrain_nav label set" {
            return Err(io(&"not a terrain_nav label set"));
        }
        let mut classes = Vec::new();
        for c in set["classes"].as_array().ok_or_else(|| io(&"no classes"))? {
            let (id, cost) = (c["id"].as_u64().unwrap_or(0), c["cost"].as_u64().unwrap_or(999));
            let name = c["name"].as_str().unwrap_or("");
            if id == 0 || id > 255 || cost > 100 || name.is_empty() {
                return Err(io(&format!("bad class {c}")));
            }
            classes.push(ClassInfo { id: id as u8, name: name.into(), cost: cost as u8 });
        }
        terrain_learn::model::check_classes(&classes).map_err(|e| io(&e))?;
        let mut loaded = Vec::new();
        for f in set["frames"].as_array().ok_or_else(|| io(&"no frames"))? {
            let id = f["id"].as_u64().ok_or_else(|| io(&"frame without id"))?;
            let rgb = image::open(dir.join(format!("frame_{id}.png"))).map_err(|e| io(&e))?.into_rgb8();
            let strokes = image::open(dir.join(format!("frame_{id}_strokes.png"))).map_err(|e| io(&e))?.into_luma8();
            if rgb.dimensions() != strokes.dimensions() {
                return Err(io(&format!("frame {id}: strokes and image differ in size")));
            }
            loaded.push((f["source"].as_str().unwrap_or("saved").to_string(), rgb, strokes));
        }
        self.classes = classes;
        let n = loaded.len();
        for (source, rgb, strokes) in loaded {
            let (w, h) = (rgb.width() as usize, rgb.height() as usize);
            let id = self.add_frame(rgb.into_raw(), w, h, format!("{source} (from {name})"), false).unwrap();
            self.set_strokes(id, strokes.into_raw())?;
        }
        if let Ok(bytes) = std::fs::read(dir.join("model.json")) {
            let model = Model::from_bytes(&bytes, &format!("label set {name}")).map_err(|e| io(&e))?;
            model.check_backbone(self.backbone.as_ref()).map_err(|e| io(&e))?;
            self.model = Some((version_of(&bytes), model));
        }
        Ok(n)
    }

    /// Names of the saved label sets.
    pub fn saved(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.store)
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .filter(|e| e.path().join("labels.json").is_file())
                    .filter_map(|e| e.file_name().into_string().ok())
                    .collect()
            })
            .unwrap_or_default();
        names.sort();
        names
    }

    /// The state as the page polls it.
    pub fn summary(&self) -> serde_json::Value {
        let frames: Vec<serde_json::Value> = self
            .frames
            .iter()
            .map(|f| serde_json::json!({ "id": f.id, "source": f.source, "width": f.width, "height": f.height, "painted": f.strokes.as_ref().map_or(0, |s| s.iter().filter(|&&c| c != 0).count()) }))
            .collect();
        let classes: Vec<serde_json::Value> =
            self.classes.iter().map(|c| serde_json::json!({ "id": c.id, "name": c.name, "cost": c.cost })).collect();
        let by_version: BTreeMap<&str, usize> =
            self.model.iter().map(|(v, m)| (v.as_str(), m.trained_pixels)).collect();
        serde_json::json!({
            "frames": frames,
            "classes": classes,
            "model": self.model.as_ref().map(|(v, _)| serde_json::json!({ "version": v, "trained_pixels": by_version[v.as_str()] })),
            "paused": self.paused,
            "robot": self.robot,
            "saved": self.saved(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 192x96: left half green, right half grey-brown.
    fn picture() -> Vec<u8> {
        let mut rgb = Vec::new();
        for y in 0..96usize {
            for x in 0..192usize {
                let n = ((x * 7 + y * 13) % 17) as u8 * 3;
                rgb.extend_from_slice(&if x < 96 { [40 + n, 140 + n, 30] } else { [140 + n, 110 + n, 80] });
            }
        }
        rgb
    }

    fn state(dir: &Path) -> TeachState {
        let bb =
            terrain_features::backbone::by_name("efficientnet-lite0", &terrain_features::backbone::default_weights())
                .unwrap();
        TeachState::new(bb, dir.to_path_buf())
    }

    fn strokes() -> Vec<u8> {
        let mut m = vec![0u8; 192 * 96];
        for y in (10..86).step_by(10) {
            for x in 20..76 {
                m[y * 192 + x] = 1;
                m[y * 192 + x + 96] = 2;
            }
        }
        m
    }

    #[test]
    fn paint_train_label_save_load() {
        let dir = std::env::temp_dir().join(format!("terrain_teach_state_{}", std::process::id()));
        let mut s = state(&dir);
        let a = s.add_frame(picture(), 192, 96, "test".into(), false).unwrap();
        let b = s.add_frame(picture(), 192, 96, "test 2".into(), false).unwrap();
        assert_eq!(s.train().unwrap_err(), TeachError::NoStrokes);
        assert_eq!(
            s.set_strokes(a, vec![1; 10]).unwrap_err(),
            TeachError::StrokeSize { id: a, got: 10, need: 192 * 96 }
        );
        let mut bad = strokes();
        bad[0] = 9;
        assert_eq!(s.set_strokes(a, bad).unwrap_err(), TeachError::UnknownClass(9));
        assert!(s.set_strokes(a, strokes()).unwrap() > 500);
        let r = s.train().unwrap();
        assert!(r.ms < 1000.0 && r.frames == 1, "trained in {} ms", r.ms);
        // The other (unpainted) frame is labelled by what was taught on the first.
        let l = s.labels(b).unwrap();
        assert_eq!((l.label[48 * 192 + 40], l.label[48 * 192 + 150]), (1, 2));
        let p = s.probe(b, 40, 48).unwrap();
        assert!(p["probabilities"][0]["p"].as_f64().unwrap() > 0.9, "{p}");
        assert_eq!(s.overlay(b).unwrap().2.len(), 192 * 96 * 3);
        // The self-check: each of the 8 lines per class left out in turn, and labelled right
        // by a model trained on the other 15; both halves lie within their strokes' spread.
        let c = s.self_check().unwrap();
        assert_eq!(
            (c["classes"][0]["strokes"].as_u64(), c["classes"][1]["checked"].as_u64()),
            (Some(8), Some(8)),
            "{c}"
        );
        assert!(c["expected_accuracy"].as_f64().unwrap() > 0.95, "{c}");
        assert_eq!(c["warnings"].as_array().unwrap().len(), 0, "{c}");
        // Both halves painted: what is left unpainted is edge segments the 16 kinds split off
        // (measured 0.081 of the frame: the pixels labelled a class, as the suggestions see them).
        let unpainted = c["unpainted"].as_f64().unwrap();
        assert!(unpainted < 0.15, "{c}");
        // Fewer drivable strokes (the top line alone), the same model: the share is of these
        // strokes, not the last ones' (the unpainted pixels are cached until the strokes change).
        let mut top = strokes();
        top.iter_mut().skip(11 * 192).for_each(|m| *m = if *m == 1 { 0 } else { *m });
        s.set_strokes(a, top).unwrap();
        let fewer = s.self_check().unwrap()["unpainted"].as_f64().unwrap();
        assert!(fewer > unpainted + 0.05, "{fewer} against {unpainted}");
        // One obstacle stroke left: nothing to check it against, and the page says so.
        let mut one = strokes();
        one.iter_mut().skip(11 * 192).for_each(|m| *m = if *m == 2 { 0 } else { *m });
        s.set_strokes(a, one).unwrap();
        s.train().unwrap();
        let c = s.self_check().unwrap();
        assert_eq!(c["classes"][1]["strokes"].as_u64(), Some(1), "{c}");
        assert!(
            c["warnings"][0].as_str().unwrap().starts_with("obstacle has 1 stroke: nothing to check it against"),
            "{c}"
        );
        s.set_strokes(a, strokes()).unwrap();
        s.train().unwrap();
        // A user class; then save, and load into a fresh state.
        s.set_class(3, "mud", 100).unwrap();
        assert!(s.set_class(4, "x", 101).is_err());
        let version = s.model.as_ref().unwrap().0.clone();
        s.save("field-1").unwrap();
        assert!(s.save("../escape").is_err(), "names cannot leave the store");
        let mut t = state(&dir);
        assert_eq!(t.load("field-1").unwrap(), 1);
        assert_eq!(t.saved(), ["field-1"]);
        assert_eq!(t.classes.len(), 3);
        assert_eq!(t.model.as_ref().unwrap().0, version, "the saved model comes back as it was");
        assert_eq!(t.frames()[0].strokes.as_deref(), Some(&strokes()[..]));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn live_frames_roll_and_pause() {
        let dir = std::env::temp_dir().join(format!("terrain_teach_live_{}", std::process::id()));
        let mut s = state(&dir);
        let first = s.add_frame(vec![0; 3 * 4], 2, 2, "live 1".into(), true).unwrap();
        s.set_strokes(first, vec![1, 0, 0, 0]).unwrap();
        for k in 0..10 {
            s.add_frame(vec![0; 3 * 4], 2, 2, format!("live {k}"), true);
        }
        assert_eq!(s.frames().len(), LIVE_FRAMES + 1, "painted frames stay, the rest roll");
        assert_eq!(s.frames()[0].id, first);
        s.paused = true;
        assert_eq!(s.add_frame(vec![0; 12], 2, 2, "live x".into(), true), None);
    }
}
