//! The stroke protocol over scenes: strokes on ONE frame per scene (made from its truth at each
//! budget and seed), a model trained on those pixels only, every OTHER frame of the scene
//! labelled and scored; a scene of one frame is stroked on its left half and scored on its
//! right. Each method (the classifier under a recipe, the colour-texture baseline) sees the
//! very same strokes. A cell of the table is the mIoU of one scene at one budget and seed.

use crate::baseline::ColourTexture;
use crate::scenes::Scene;
use crate::score::{counts, mean_of};
use crate::strokes::{make_strokes, Ids, Roi, StrokeParams, DEFAULT_SPLIT};
use std::path::{Path, PathBuf};
use terrain_features::backbone::{Backbone, FeatureGrid};
use terrain_learn::classify::{classify, Abstain, LabelImage, UNTAUGHT};
use terrain_learn::kinds::unpainted;
use terrain_learn::model::{default_classes, Model};
use terrain_learn::self_check::leave_one_stroke_out;
use terrain_learn::suggest::{suggest, Looked, SuggestParams, Suggestion};
use terrain_learn::{FrameFeatures, Recipe, Samples};

/// The protocol's budgets (share of the frame stroked) and seeds.
pub const BUDGETS: [f64; 4] = [0.0025, 0.005, 0.01, 0.02];
pub const SEEDS: [u64; 3] = [0, 1, 2];

#[derive(Debug, Clone, PartialEq)]
pub enum Method {
    Classifier(Recipe),
    ColourTexture,
}

impl Method {
    pub fn name(&self) -> String {
        match self {
            Method::Classifier(r) => format!("terrain_nav {}", r.name()),
            Method::ColourTexture => "colour-texture baseline".into(),
        }
    }
}

/// Where strokes come from.
#[derive(Debug, Clone)]
pub enum StrokeSource {
    /// This crate's port of the eval-kit.
    Port(StrokeParams),
    /// The eval-kit itself: `python3 DIR/make_strokes.py`.
    EvalKit(PathBuf),
}

impl StrokeSource {
    pub fn describe(&self) -> String {
        match self {
            StrokeSource::Port(_) => "terrain_nav's port of the eval-kit's make_strokes".into(),
            StrokeSource::EvalKit(d) => format!("{}", d.join("make_strokes.py").display()),
        }
    }
}

pub struct Options {
    pub budgets: Vec<f64>,
    pub seeds: Vec<u64>,
    pub strokes: StrokeSource,
    /// Truth ids scored as drivable and as obstacle (others are not scored).
    pub drivable: Vec<u8>,
    pub obstacle: Vec<u8>,
    pub max_per_class: usize,
    pub teaching: Teaching,
    /// Also run the classifier's self-check (leave one stroke out) on each cell's strokes, to
    /// see how well its expected accuracy foretells the scored one.
    pub self_check: bool,
    /// The classifier's novelty threshold: above it a pixel is untaught, scored as obstacle (a
    /// robot must not drive on what nothing taught resembles). `None`: the model's own,
    /// calibrated on the stroked frame; infinity: every pixel a class.
    pub untaught_novelty: Option<f32>,
    /// Where the eval-kit's strokes and truth PNGs are written (and kept).
    pub work_dir: PathBuf,
}

/// mIoU per (method, scene, budget, seed); `None` where a frame had nothing to score.
pub struct Results {
    pub methods: Vec<Method>,
    pub scenes: Vec<String>,
    pub budgets: Vec<f64>,
    pub seeds: Vec<u64>,
    pub cells: Vec<Option<f64>>,
    /// Per cell, the share of scored pixels the method left untaught (0 for methods that
    /// always answer a class).
    pub untaught: Vec<Option<f64>>,
    /// Per cell, the classifier's self-check: its expected accuracy (with `Options::self_check`).
    pub self_check: Vec<Option<f64>>,
}

impl Results {
    fn index(&self, m: usize, s: usize, b: usize, seed: usize) -> usize {
        ((m * self.scenes.len() + s) * self.budgets.len() + b) * self.seeds.len() + seed
    }

    pub fn get(&self, m: usize, s: usize, b: usize, seed: usize) -> Option<f64> {
        self.cells[self.index(m, s, b, seed)]
    }

    /// Mean over the scenes of method `m` at budget `b`, seed `seed`.
    pub fn over_scenes(&self, m: usize, b: usize, seed: usize) -> Option<f64> {
        mean_of((0..self.scenes.len()).map(|s| self.get(m, s, b, seed)))
    }

    /// (mean over seeds, spread = max − min over seeds) of the scene means.
    pub fn summary(&self, m: usize, b: usize) -> Option<(f64, f64)> {
        let v: Vec<f64> = (0..self.seeds.len()).filter_map(|s| self.over_scenes(m, b, s)).collect();
        (!v.is_empty()).then(|| {
            (
                v.iter().sum::<f64>() / v.len() as f64,
                v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min),
            )
        })
    }

    /// The lowest seed's mean over scenes.
    pub fn worst_seed(&self, m: usize, b: usize) -> Option<f64> {
        (0..self.seeds.len()).filter_map(|k| self.over_scenes(m, b, k)).min_by(f64::total_cmp)
    }

    /// The lowest single cell (one scene at one seed): (mIoU, scene, seed index).
    pub fn worst_cell(&self, m: usize, b: usize) -> Option<(f64, usize, usize)> {
        (0..self.scenes.len())
            .flat_map(|s| (0..self.seeds.len()).filter_map(move |k| self.get(m, s, b, k).map(|v| (v, s, k))))
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    pub fn self_check_at(&self, m: usize, s: usize, b: usize, seed: usize) -> Option<f64> {
        self.self_check[self.index(m, s, b, seed)]
    }

    pub fn untaught_at(&self, m: usize, s: usize, b: usize, seed: usize) -> Option<f64> {
        self.untaught[self.index(m, s, b, seed)]
    }

    /// The share of scored pixels left untaught, mean over scenes and seeds.
    pub fn untaught_share(&self, m: usize, b: usize) -> Option<f64> {
        mean_of((0..self.scenes.len()).flat_map(|s| (0..self.seeds.len()).map(move |k| self.untaught_at(m, s, b, k))))
    }

    /// Pearson's correlation over the cells of method `m` between the self-check's expected
    /// accuracy and the scored mIoU, with the number of cells (`None` under three).
    pub fn self_check_correlation(&self, m: usize) -> Option<(f64, usize)> {
        let pairs: Vec<(f64, f64)> = (0..self.scenes.len())
            .flat_map(|s| (0..self.budgets.len()).flat_map(move |b| (0..self.seeds.len()).map(move |k| (s, b, k))))
            .filter_map(|(s, b, k)| Some((self.self_check[self.index(m, s, b, k)]?, self.get(m, s, b, k)?)))
            .collect();
        let n = pairs.len();
        if n < 3 {
            return None;
        }
        let mean = |f: fn(&(f64, f64)) -> f64| pairs.iter().map(f).sum::<f64>() / n as f64;
        let (mx, my) = (mean(|p| p.0), mean(|p| p.1));
        let cov: f64 = pairs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let (vx, vy): (f64, f64) =
            (pairs.iter().map(|p| (p.0 - mx).powi(2)).sum(), pairs.iter().map(|p| (p.1 - my).powi(2)).sum());
        (vx > 0.0 && vy > 0.0).then(|| (cov / (vx * vy).sqrt(), n))
    }

    /// One scene's mean over seeds.
    pub fn scene_mean(&self, m: usize, s: usize, b: usize) -> Option<f64> {
        mean_of((0..self.seeds.len()).map(|seed| self.get(m, s, b, seed)))
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    #[error("{0}")]
    Io(String),
    #[error("the eval-kit's make_strokes.py failed ({cmd}): {stderr}")]
    EvalKit { cmd: String, stderr: String },
    #[error("{0}")]
    Train(String),
}

/// How the strokes are given (#36: the yardstick measures teaching as people do it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Teaching {
    /// The whole budget at once, on the scene's first frame (the eval-kit's protocol).
    OneRound,
    /// Half the budget as in one round; a model trained on it suggests where to paint next
    /// (`terrain_learn::suggest` over the stroked frame); the other half is placed by the same
    /// stroke rules inside the suggested regions, the truth there taken as the operator's
    /// answer; the model scored is trained on both halves.
    TwoRounds,
    /// Two rounds' peers, to tell what the suggestions add from what splitting the budget
    /// does: the second half placed by the usual rules with another seed, anywhere a stroke
    /// may go.
    TwoDraws,
    /// The second half inside the regions round one labelled wrong on the stroked frame (the
    /// truth known): what the best suggestions over that frame could give.
    TwoRoundsOracle,
    /// Half the budget on each of the scene's first two frames, the others scored (scenes of
    /// fewer than three frames have no cell).
    TwoFrames,
}

impl Teaching {
    /// By its command-line name: one-round, two-rounds, two-frames.
    pub fn by_name(name: &str) -> Result<Teaching, String> {
        match name {
            "one-round" => Ok(Teaching::OneRound),
            "two-rounds" => Ok(Teaching::TwoRounds),
            "two-draws" => Ok(Teaching::TwoDraws),
            "two-rounds-oracle" => Ok(Teaching::TwoRoundsOracle),
            "two-frames" => Ok(Teaching::TwoFrames),
            _ => {
                Err(format!("no teaching {name:?}: one-round, two-rounds, two-draws, two-rounds-oracle or two-frames"))
            }
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Teaching::OneRound => "one round",
            Teaching::TwoRounds => "two rounds (the second inside the suggested regions)",
            Teaching::TwoDraws => "two draws (the second half anywhere, another seed)",
            Teaching::TwoRoundsOracle => "two rounds (the second inside round one's mistakes)",
            Teaching::TwoFrames => "two frames",
        }
    }
}

/// How a scene is run: the stroked frames, where strokes go, the scored frames and their ROI.
pub struct Task {
    pub stroked: Vec<usize>,
    pub stroke_roi: Option<Roi>,
    pub scored: Vec<usize>,
    pub score_roi: Option<Roi>,
}

/// The scene's task under `teaching`; `None` where the scene cannot be taught so.
pub fn task(scene: &Scene, teaching: Teaching) -> Option<Task> {
    let n = scene.frames.len();
    match teaching {
        Teaching::TwoFrames if n < 3 => None,
        Teaching::TwoFrames => {
            Some(Task { stroked: vec![0, 1], stroke_roi: None, scored: (2..n).collect(), score_roi: None })
        }
        _ if n == 1 => Some(Task {
            stroked: vec![0],
            stroke_roi: Some(Roi::LEFT_HALF),
            scored: vec![0],
            score_roi: Some(Roi::RIGHT_HALF),
        }),
        _ => Some(Task { stroked: vec![0], stroke_roi: None, scored: (1..n).collect(), score_roi: None }),
    }
}

/// Strokes the eval-kit's `make_strokes.py` makes from `truth` (a `width`-wide mask); its PNGs
/// are written in `work` under `name`.
#[allow(clippy::too_many_arguments)]
fn eval_kit_strokes(
    dir: &Path,
    work: &Path,
    name: &str,
    truth: &[u8],
    width: usize,
    roi: Option<Roi>,
    opts: &Options,
    budget: f64,
    split: f64,
    seed: u64,
) -> Result<Vec<u8>, ProtocolError> {
    let io = |e: &dyn std::fmt::Display| ProtocolError::Io(e.to_string());
    std::fs::create_dir_all(work).map_err(|e| io(&e))?;
    let truth_png = work.join(format!("{name}_truth.png"));
    let height = truth.len() / width.max(1);
    let mask = image::GrayImage::from_raw(width as u32, height as u32, truth.to_vec()).expect("size");
    terrain_core::atomic::save_png_atomic(&mask, &truth_png).map_err(|e| io(&e))?;
    let out = work.join(format!("{name}_{budget}_{seed}_strokes.png"));
    let ids = |v: &[u8]| v.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",");
    let mut cmd = std::process::Command::new("python3");
    cmd.arg(dir.join("make_strokes.py")).arg("--gt").arg(&truth_png).args([
        "--gt-drivable",
        &ids(&opts.drivable),
        "--gt-obstacle",
        &ids(&opts.obstacle),
    ]);
    cmd.args(["--budget", &budget.to_string(), "--seed", &seed.to_string()]).arg("--out").arg(&out);
    if let Some(r) = roi {
        cmd.args(["--roi", &r.arg()]);
    }
    if split != DEFAULT_SPLIT {
        cmd.args(["--split", &split.to_string()]);
    }
    let shown = format!("{cmd:?}");
    let done = cmd.output().map_err(|e| ProtocolError::EvalKit { cmd: shown.clone(), stderr: e.to_string() })?;
    if !done.status.success() {
        return Err(ProtocolError::EvalKit {
            cmd: shown,
            stderr: String::from_utf8_lossy(&done.stderr).trim().to_string(),
        });
    }
    let m = image::open(&out).map_err(|e| io(&e))?.to_luma8();
    Ok(m.into_raw())
}

/// One scored frame's labels, for whoever wants to look at them (overlays).
pub struct Labelled<'a> {
    pub method: usize,
    pub scene: &'a Scene,
    pub budget: f64,
    pub seed: u64,
    /// The frame labelled, and the strokes painted on it (if it was stroked).
    pub frame: usize,
    pub labels: &'a [u8],
    pub strokes: Option<&'a [u8]>,
    pub task: &'a Task,
}

/// Strokes the self-check leaves out at most (as `terrain_nav train`).
pub const SELF_CHECK_STROKES: usize = 24;

/// The seed of the second round's strokes (another draw than the first's).
const SECOND_ROUND_SEED: u64 = 1000;

/// Strokes from `truth` by the options' stroke source.
#[allow(clippy::too_many_arguments)]
fn strokes_from(
    opts: &Options,
    name: &str,
    truth: &[u8],
    width: usize,
    roi: Option<Roi>,
    budget: f64,
    split: f64,
    seed: u64,
) -> Result<Vec<u8>, ProtocolError> {
    match &opts.strokes {
        StrokeSource::Port(p) => Ok(make_strokes(
            truth,
            width,
            Ids { drivable: &opts.drivable, obstacle: &opts.obstacle },
            budget,
            seed,
            roi,
            &StrokeParams { split, ..*p },
        )),
        StrokeSource::EvalKit(dir) => {
            eval_kit_strokes(dir, &opts.work_dir, name, truth, width, roi, opts, budget, split, seed)
        }
    }
}

/// The drivable class's share of the scored pixels of `truth` (drivable and obstacle ids):
/// how an operator asked to paint inside some regions splits the strokes, painting what is
/// there rather than half of each whatever is there. `None` if neither is there.
pub fn drivable_share(truth: &[u8], opts: &Options) -> Option<f64> {
    let count = |ids: &[u8]| truth.iter().filter(|t| ids.contains(t)).count();
    let (d, o) = (count(&opts.drivable), count(&opts.obstacle));
    (d + o > 0).then(|| d as f64 / (d + o) as f64)
}

/// The classifier's model from strokes on described frames (`(frame, strokes)` pairs), its
/// untaught threshold calibrated on those frames.
fn fit(
    backbone: &dyn Backbone,
    frames: &[FrameFeatures],
    taught: &[(usize, Vec<u8>)],
    max_per_class: usize,
) -> Result<Model, String> {
    let mut samples = Samples::default();
    for (i, strokes) in taught {
        samples.add_frame(&frames[*i], strokes, max_per_class);
    }
    let mut model = Model::fit(backbone, &samples, default_classes(), None).map_err(|e| e.to_string())?;
    model.calibrate_untaught(&taught.iter().map(|(i, _)| &frames[*i]).collect::<Vec<_>>());
    Ok(model)
}

/// The truth of `truth` inside the suggested regions (others 0: no class, never stroked).
pub fn truth_inside(truth: &[u8], width: usize, regions: &[Suggestion]) -> Vec<u8> {
    let mut out = vec![0u8; truth.len()];
    for s in regions {
        let (x0, y0, x1, y1) = s.bbox;
        for y in y0..y1 {
            out[y * width + x0..y * width + x1].copy_from_slice(&truth[y * width + x0..y * width + x1]);
        }
    }
    out
}

/// The strokes of one (scene, budget, seed) under `teaching`, as `(frame, strokes)` pairs.
/// The second round asks `first_recipe` (the first classifier method's) where to paint.
#[allow(clippy::too_many_arguments)]
fn teach(
    backbone: &dyn Backbone,
    scene: &Scene,
    t: &Task,
    teaching: Teaching,
    first_recipe: Option<&[FrameFeatures]>,
    opts: &Options,
    budget: f64,
    seed: u64,
) -> Result<Vec<(usize, Vec<u8>)>, ProtocolError> {
    let on = |i: usize, truth: &[u8], tag: &str, budget: f64, split: f64, seed: u64| {
        let f = &scene.frames[i];
        let name = format!("{}_{}{tag}", scene.name, f.name);
        strokes_from(opts, &name, truth, f.width, t.stroke_roi, budget, split, seed)
    };
    match teaching {
        Teaching::OneRound => {
            let i = t.stroked[0];
            Ok(vec![(i, on(i, &scene.frames[i].truth, "", budget, DEFAULT_SPLIT, seed)?)])
        }
        Teaching::TwoFrames => t
            .stroked
            .iter()
            .map(|&i| Ok((i, on(i, &scene.frames[i].truth, "", budget / 2.0, DEFAULT_SPLIT, seed)?)))
            .collect(),
        Teaching::TwoRounds | Teaching::TwoDraws | Teaching::TwoRoundsOracle => {
            let i = t.stroked[0];
            let f = &scene.frames[i];
            let first = on(i, &f.truth, "", budget / 2.0, DEFAULT_SPLIT, seed)?;
            let regions = match teaching {
                Teaching::TwoDraws => Vec::new(),
                _ => {
                    let frames = first_recipe
                        .ok_or_else(|| ProtocolError::Train("two rounds need a classifier method to suggest".into()))?;
                    let model = fit(backbone, frames, &[(i, first.clone())], opts.max_per_class).map_err(|e| {
                        ProtocolError::Train(format!("{} at {budget} seed {seed}, round one: {e}", scene.name))
                    })?;
                    let labels = classify(&model, &frames[i], Abstain::of(&model));
                    let (wrong, kinds) = match teaching {
                        Teaching::TwoRoundsOracle => (Some(mistakes(&labels, &f.truth, opts)), None),
                        // The kinds of ground the first strokes never touched are asked about too.
                        _ => (None, unpainted(&model, &frames[i], &labels, &first)),
                    };
                    let looked = match &wrong {
                        Some(m) => Looked::from(m),
                        None => Looked { labels: &labels, unpainted: kinds.as_deref() },
                    };
                    second_round_regions(looked, t)
                }
            };
            // The operator paints what the regions hold; where they hold nothing the truth
            // scores (or nothing was suggested), the second half goes by the usual rules, so
            // every mode spends the same budget.
            let inside = truth_inside(&f.truth, f.width, &regions);
            let (truth, split) = match drivable_share(&inside, opts) {
                Some(split) => (inside, split),
                None => (f.truth.clone(), DEFAULT_SPLIT),
            };
            let second = on(i, &truth, "_round2", budget / 2.0, split, seed + SECOND_ROUND_SEED)?;
            let merged = first.iter().zip(&second).map(|(&a, &b)| if a != 0 { a } else { b }).collect();
            Ok(vec![(i, merged)])
        }
    }
}

/// Where round two paints on the stroked frame: the five regions `suggest` ranks first on it,
/// inside the stroke ROI.
fn second_round_regions(looked: Looked, t: &Task) -> Vec<Suggestion> {
    let (width, height) = (looked.labels.width, looked.labels.height);
    suggest(&[looked], &SuggestParams { top: 5, ..SuggestParams::default() })
        .into_iter()
        .filter(|s| t.stroke_roi.is_none_or(|r| r.contains(s.centre.0, s.centre.1, width, height)))
        .collect()
}

/// `labels` with round one's mistakes as the only doubt: confidence 0 where the label, as
/// scored (untaught as obstacle), is wrong on a scored pixel of `truth`, 1 elsewhere, nothing
/// untaught (and no probabilities: `suggest` reads none); `suggest` then ranks the mistakes as
/// it ranks unsure ground.
fn mistakes(labels: &LabelImage, truth: &[u8], opts: &Options) -> LabelImage {
    let confidence = labels
        .label
        .iter()
        .zip(truth)
        .map(|(&l, t)| {
            let p = scored_as(l);
            let wrong = (opts.drivable.contains(t) && p != 1) || (opts.obstacle.contains(t) && p != 2);
            if wrong {
                0.0
            } else {
                1.0
            }
        })
        .collect();
    LabelImage {
        width: labels.width,
        height: labels.height,
        label: labels.label.clone(),
        confidence,
        probabilities: Vec::new(),
        novelty: vec![0.0; truth.len()],
    }
}

/// A label as the protocol scores it: untaught is obstacle (#36), the rest as labelled.
fn scored_as(label: u8) -> u8 {
    if label == UNTAUGHT {
        2
    } else {
        label
    }
}

/// Runs every method on every scene at every budget and seed, taught as `teaching` says.
/// `progress(done, total)` after each (scene, budget, seed); `look` sees every scored frame's
/// labels.
pub fn run(
    backbone: &dyn Backbone,
    scenes: &[Scene],
    methods: &[Method],
    opts: &Options,
    mut progress: impl FnMut(usize, usize),
    mut look: impl FnMut(Labelled),
) -> Result<Results, ProtocolError> {
    let mut r = Results {
        methods: methods.to_vec(),
        scenes: scenes.iter().map(|s| s.name.clone()).collect(),
        budgets: opts.budgets.clone(),
        seeds: opts.seeds.clone(),
        cells: Vec::new(),
        untaught: Vec::new(),
        self_check: Vec::new(),
    };
    r.cells = vec![None; methods.len() * scenes.len() * r.budgets.len() * r.seeds.len()];
    r.untaught = r.cells.clone();
    r.self_check = r.cells.clone();
    let total = scenes.len() * r.budgets.len() * r.seeds.len();
    let mut done = 0;
    for (si, scene) in scenes.iter().enumerate() {
        let Some(t) = task(scene, opts.teaching) else {
            done += r.budgets.len() * r.seeds.len();
            progress(done, total);
            continue;
        };
        let grids: Vec<FeatureGrid> =
            scene.frames.iter().map(|f| backbone.features(&f.rgb, f.width, f.height)).collect();
        // Each frame described once per recipe.
        let described: Vec<Option<Vec<FrameFeatures>>> = methods
            .iter()
            .map(|m| match m {
                Method::Classifier(recipe) => Some(
                    scene
                        .frames
                        .iter()
                        .zip(&grids)
                        .map(|(f, g)| FrameFeatures::new(recipe, g.clone(), &f.rgb, f.width, f.height))
                        .collect(),
                ),
                Method::ColourTexture => None,
            })
            .collect();
        let first_recipe = described.iter().flatten().next().map(Vec::as_slice);
        for (bi, &budget) in r.budgets.clone().iter().enumerate() {
            for (ki, &seed) in r.seeds.clone().iter().enumerate() {
                let taught = teach(backbone, scene, &t, opts.teaching, first_recipe, opts, budget, seed)?;
                let train_error =
                    |e: String| ProtocolError::Train(format!("{} at {budget} seed {seed}: {e}", scene.name));
                for (mi, m) in methods.iter().enumerate() {
                    let labels: Vec<Vec<u8>> = match (m, &described[mi]) {
                        (Method::Classifier(_), Some(frames)) => {
                            let model = fit(backbone, frames, &taught, opts.max_per_class).map_err(train_error)?;
                            if opts.self_check {
                                let pairs: Vec<_> = taught.iter().map(|(i, s)| (&frames[*i], s.as_slice())).collect();
                                let check = leave_one_stroke_out(
                                    backbone,
                                    &pairs,
                                    &model.classes,
                                    opts.max_per_class,
                                    SELF_CHECK_STROKES,
                                    |_, _| {},
                                )
                                .map_err(|e| train_error(e.to_string()))?;
                                let cell = r.index(mi, si, bi, ki);
                                r.self_check[cell] = check.expected_accuracy();
                            }
                            let mut abstain = Abstain::of(&model);
                            if let Some(t) = opts.untaught_novelty {
                                abstain.max_novelty = t;
                            }
                            t.scored.iter().map(|&i| classify(&model, &frames[i], abstain).label).collect()
                        }
                        _ => {
                            let stroked: Vec<_> = taught
                                .iter()
                                .map(|(i, s)| {
                                    let f = &scene.frames[*i];
                                    (f.rgb.as_slice(), f.width, f.height, s.as_slice())
                                })
                                .collect();
                            let b = ColourTexture::train(&stroked, opts.max_per_class)
                                .map_err(|e| train_error(e.to_string()))?;
                            t.scored
                                .iter()
                                .map(|&i| b.label(&scene.frames[i].rgb, scene.frames[i].width, scene.frames[i].height))
                                .collect()
                        }
                    };
                    let (mut per_frame, mut untaught) = (Vec::new(), Vec::new());
                    for (&i, l) in t.scored.iter().zip(&labels) {
                        let strokes = taught.iter().find(|(k, _)| *k == i).map(|(_, s)| s.as_slice());
                        look(Labelled { method: mi, scene, budget, seed, frame: i, labels: l, strokes, task: &t });
                        let f = &scene.frames[i];
                        let c = counts(l, &f.truth, f.width, &opts.drivable, &opts.obstacle, t.score_roi);
                        untaught.push((c.scored > 0).then(|| c.untaught as f64 / c.scored as f64));
                        let scored = l.iter().map(|&p| scored_as(p)).collect::<Vec<u8>>();
                        per_frame.push(
                            counts(&scored, &f.truth, f.width, &opts.drivable, &opts.obstacle, t.score_roi).miou(),
                        );
                    }
                    let cell = r.index(mi, si, bi, ki);
                    r.cells[cell] = mean_of(per_frame);
                    r.untaught[cell] = mean_of(untaught);
                }
                done += 1;
                progress(done, total);
            }
        }
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenes::Frame;

    /// The eval-kit's command line, with a stand-in make_strokes.py that records its
    /// arguments and answers a fixed mask: what terrain_nav asks of it, and what it reads back.
    #[test]
    fn eval_kit_strokes_are_asked_for_as_the_eval_kit_documents() {
        let dir = std::env::temp_dir().join(format!("terrain_evalkit_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let answer = dir.join("answer.png");
        image::GrayImage::from_fn(4, 2, |x, _| image::Luma([(x % 3) as u8])).save(&answer).unwrap();
        let script = format!(
            "import sys, shutil\nopen(r'{}', 'w').write(' '.join(sys.argv[1:]))\nout = sys.argv[sys.argv.index('--out') + 1]\nshutil.copy(r'{}', out)\n",
            dir.join("args.txt").display(),
            answer.display()
        );
        std::fs::write(dir.join("make_strokes.py"), script).unwrap();
        let scene = Scene {
            name: "one".into(),
            frames: vec![Frame {
                name: "f".into(),
                width: 4,
                height: 2,
                rgb: vec![0; 24],
                truth: vec![1, 1, 2, 2, 1, 1, 2, 2],
            }],
        };
        let t = task(&scene, Teaching::OneRound).unwrap();
        let opts = Options {
            budgets: vec![0.005],
            seeds: vec![2],
            strokes: StrokeSource::EvalKit(dir.clone()),
            drivable: vec![1, 3],
            obstacle: vec![2],
            max_per_class: 10,
            teaching: Teaching::OneRound,
            self_check: false,
            untaught_novelty: None,
            work_dir: dir.join("work"),
        };
        let f = &scene.frames[0];
        let mask =
            eval_kit_strokes(&dir, &opts.work_dir, "one_f", &f.truth, f.width, t.stroke_roi, &opts, 0.005, 0.5, 2)
                .unwrap();
        assert_eq!(mask, vec![0, 1, 2, 0, 0, 1, 2, 0]);
        let args = std::fs::read_to_string(dir.join("args.txt")).unwrap();
        assert!(args.contains("--gt-drivable 1,3 --gt-obstacle 2 --budget 0.005 --seed 2"), "{args}");
        assert!(args.ends_with("--roi 0,0.5,0,1"), "one frame: strokes on its left half: {args}");
        // The truth it was given is the frame's.
        let gt = args.split_whitespace().skip_while(|a| *a != "--gt").nth(1).unwrap();
        assert_eq!(image::open(gt).unwrap().to_luma8().into_raw(), scene.frames[0].truth);
        // A second round's share of drivable is asked for as --split, and only then.
        eval_kit_strokes(&dir, &opts.work_dir, "one_f", &f.truth, f.width, None, &opts, 0.005, 0.25, 2).unwrap();
        let args = std::fs::read_to_string(dir.join("args.txt")).unwrap();
        assert!(args.ends_with("--split 0.25"), "{args}");
        // What the suggested regions hold sets it: drivable ids 1 and 3 against obstacle 2,
        // unscored 0 and 7 left out; nothing scored there, no share.
        assert_eq!(drivable_share(&[1, 3, 2, 2, 2, 2, 0, 7], &opts), Some(2.0 / 6.0));
        assert_eq!(drivable_share(&[0, 7, 0], &opts), None);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_oracle_asks_about_round_ones_mistakes_in_the_stroke_roi() {
        // 64×32, all labelled drivable and sure; the truth has an obstacle square at x, y
        // 8..24 (missed) and one at x 40..56 (on the right half, where no stroke goes), and
        // one untaught pixel on obstacle (right, as scored).
        let (w, h) = (64, 32);
        let mut labels = LabelImage {
            width: w,
            height: h,
            label: vec![1; w * h],
            confidence: vec![0.95; w * h],
            probabilities: vec![vec![0.95; w * h], vec![0.05; w * h]],
            novelty: vec![0.5; w * h],
        };
        let mut truth = vec![1u8; w * h];
        for y in 8..24 {
            for x in (8..24).chain(40..56) {
                truth[y * w + x] = 2;
            }
        }
        labels.label[8 * w + 8] = UNTAUGHT;
        let opts = Options {
            budgets: vec![0.01],
            seeds: vec![0],
            strokes: StrokeSource::Port(StrokeParams::default()),
            drivable: vec![1],
            obstacle: vec![2],
            max_per_class: 10,
            teaching: Teaching::TwoRoundsOracle,
            self_check: false,
            untaught_novelty: None,
            work_dir: std::env::temp_dir(),
        };
        let m = mistakes(&labels, &truth, &opts);
        let wrong: Vec<usize> = (0..w * h).filter(|&k| m.confidence[k] == 0.0).collect();
        assert_eq!(wrong.len(), 2 * 16 * 16 - 1);
        assert!(m.novelty.iter().all(|&n| n == 0.0));
        let scene = Scene {
            name: "one".into(),
            frames: vec![Frame { name: "f".into(), width: w, height: h, rgb: vec![0; w * h * 3], truth }],
        };
        let t = task(&scene, Teaching::TwoRoundsOracle).unwrap();
        let regions = second_round_regions(Looked::from(&m), &t);
        assert_eq!(regions.len(), 1, "the right half's mistake is where the score is: not painted");
        assert_eq!(regions[0].bbox, (8, 8, 24, 24));
        // By name, as the command line gives it.
        assert_eq!(Teaching::by_name("two-rounds-oracle"), Ok(Teaching::TwoRoundsOracle));
        assert_eq!(Teaching::by_name("two-draws"), Ok(Teaching::TwoDraws));
    }
}
