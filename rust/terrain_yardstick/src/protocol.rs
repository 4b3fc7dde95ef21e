//! The stroke protocol over scenes: strokes on ONE frame per scene (made from its truth at each
//! budget and seed), a model trained on those pixels only, every OTHER frame of the scene
//! labelled and scored; a scene of one frame is stroked on its left half and scored on its
//! right. Each method (the classifier under a recipe, the colour-texture baseline) sees the
//! very same strokes. A cell of the table is the mIoU of one scene at one budget and seed.

use crate::baseline::ColourTexture;
use crate::scenes::Scene;
use crate::score::{counts, mean_of};
use crate::strokes::{make_strokes, Ids, Roi, StrokeParams};
use std::path::{Path, PathBuf};
use terrain_features::backbone::{Backbone, FeatureGrid};
use terrain_learn::classify::{classify, Abstain};
use terrain_learn::model::{default_classes, Model};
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

/// How a scene is run: the stroked frame, where strokes go, the scored frames and their ROI.
pub struct Task {
    pub stroked: usize,
    pub stroke_roi: Option<Roi>,
    pub scored: Vec<usize>,
    pub score_roi: Option<Roi>,
}

pub fn task(scene: &Scene) -> Task {
    if scene.frames.len() == 1 {
        Task { stroked: 0, stroke_roi: Some(Roi::LEFT_HALF), scored: vec![0], score_roi: Some(Roi::RIGHT_HALF) }
    } else {
        Task { stroked: 0, stroke_roi: None, scored: (1..scene.frames.len()).collect(), score_roi: None }
    }
}

fn eval_kit_strokes(
    dir: &Path,
    work: &Path,
    scene: &Scene,
    t: &Task,
    opts: &Options,
    budget: f64,
    seed: u64,
) -> Result<Vec<u8>, ProtocolError> {
    let f = &scene.frames[t.stroked];
    let io = |e: &dyn std::fmt::Display| ProtocolError::Io(e.to_string());
    std::fs::create_dir_all(work).map_err(|e| io(&e))?;
    let truth = work.join(format!("{}_{}_truth.png", scene.name, f.name));
    if !truth.exists() {
        let mask = image::GrayImage::from_raw(f.width as u32, f.height as u32, f.truth.clone()).expect("size");
        terrain_core::atomic::save_png_atomic(&mask, &truth).map_err(|e| io(&e))?;
    }
    let out = work.join(format!("{}_{budget}_{seed}_strokes.png", scene.name));
    let ids = |v: &[u8]| v.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",");
    let mut cmd = std::process::Command::new("python3");
    cmd.arg(dir.join("make_strokes.py")).arg("--gt").arg(&truth).args([
        "--gt-drivable",
        &ids(&opts.drivable),
        "--gt-obstacle",
        &ids(&opts.obstacle),
    ]);
    cmd.args(["--budget", &budget.to_string(), "--seed", &seed.to_string()]).arg("--out").arg(&out);
    if let Some(r) = t.stroke_roi {
        cmd.args(["--roi", &r.arg()]);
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
    /// The frame labelled, and the strokes of the stroked frame.
    pub frame: usize,
    pub labels: &'a [u8],
    pub strokes: &'a [u8],
    pub task: &'a Task,
}

/// Runs every method on every scene at every budget and seed. `progress(done, total)` after
/// each (scene, budget, seed); `look` sees every scored frame's labels.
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
    };
    r.cells = vec![None; methods.len() * scenes.len() * r.budgets.len() * r.seeds.len()];
    let total = scenes.len() * r.budgets.len() * r.seeds.len();
    let mut done = 0;
    for (si, scene) in scenes.iter().enumerate() {
        let t = task(scene);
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
        let stroked = &scene.frames[t.stroked];
        for (bi, &budget) in r.budgets.clone().iter().enumerate() {
            for (ki, &seed) in r.seeds.clone().iter().enumerate() {
                let strokes = match &opts.strokes {
                    StrokeSource::Port(p) => make_strokes(
                        &stroked.truth,
                        stroked.width,
                        Ids { drivable: &opts.drivable, obstacle: &opts.obstacle },
                        budget,
                        seed,
                        t.stroke_roi,
                        p,
                    ),
                    StrokeSource::EvalKit(dir) => eval_kit_strokes(dir, &opts.work_dir, scene, &t, opts, budget, seed)?,
                };
                for (mi, m) in methods.iter().enumerate() {
                    let labels: Vec<Vec<u8>> = match (m, &described[mi]) {
                        (Method::Classifier(_), Some(frames)) => {
                            let mut samples = Samples::default();
                            samples.add_frame(&frames[t.stroked], &strokes, opts.max_per_class);
                            let model = Model::fit(backbone, &samples, default_classes(), None).map_err(|e| {
                                ProtocolError::Train(format!("{} at {budget} seed {seed}: {e}", scene.name))
                            })?;
                            t.scored.iter().map(|&i| classify(&model, &frames[i], Abstain::default()).label).collect()
                        }
                        _ => {
                            let b = ColourTexture::train(
                                &stroked.rgb,
                                stroked.width,
                                stroked.height,
                                &strokes,
                                opts.max_per_class,
                            )
                            .map_err(|e| {
                                ProtocolError::Train(format!("{} at {budget} seed {seed}: {e}", scene.name))
                            })?;
                            t.scored
                                .iter()
                                .map(|&i| b.label(&scene.frames[i].rgb, scene.frames[i].width, scene.frames[i].height))
                                .collect()
                        }
                    };
                    for (&i, l) in t.scored.iter().zip(&labels) {
                        look(Labelled {
                            method: mi,
                            scene,
                            budget,
                            seed,
                            frame: i,
                            labels: l,
                            strokes: &strokes,
                            task: &t,
                        });
                    }
                    let per_frame = t.scored.iter().zip(&labels).map(|(&i, l)| {
                        let f = &scene.frames[i];
                        counts(l, &f.truth, f.width, &opts.drivable, &opts.obstacle, t.score_roi).miou()
                    });
                    let cell = r.index(mi, si, bi, ki);
                    r.cells[cell] = mean_of(per_frame);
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
        let t = task(&scene);
        let opts = Options {
            budgets: vec![0.005],
            seeds: vec![2],
            strokes: StrokeSource::EvalKit(dir.clone()),
            drivable: vec![1, 3],
            obstacle: vec![2],
            max_per_class: 10,
            work_dir: dir.join("work"),
        };
        let mask = eval_kit_strokes(&dir, &opts.work_dir, &scene, &t, &opts, 0.005, 2).unwrap();
        assert_eq!(mask, vec![0, 1, 2, 0, 0, 1, 2, 0]);
        let args = std::fs::read_to_string(dir.join("args.txt")).unwrap();
        assert!(args.contains("--gt-drivable 1,3 --gt-obstacle 2 --budget 0.005 --seed 2"), "{args}");
        assert!(args.ends_with("--roi 0,0.5,0,1"), "one frame: strokes on its left half: {args}");
        // The truth it was given is the frame's.
        let gt = args.split_whitespace().skip_while(|a| *a != "--gt").nth(1).unwrap();
        assert_eq!(image::open(gt).unwrap().to_luma8().into_raw(), scene.frames[0].truth);
        std::fs::remove_dir_all(&dir).ok();
    }
}
