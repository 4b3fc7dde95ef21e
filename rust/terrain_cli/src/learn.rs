//! `terrain_nav train | classify | eval`: the paper's teach-and-label loop on image files.

use crate::progress::Progress;
use anyhow::{bail, Context, Result};
use clap::Args;
use image::{GrayImage, RgbImage};
use std::path::{Path, PathBuf};
use terrain_core::atomic::{save_png_atomic, write_atomic};
use terrain_features::backbone::{self, Backbone};
use terrain_gpu::{Backends, ComputeChoice, DenseLabeller};
use terrain_learn::classify::{classify, overlay, Abstain, UNTAUGHT};
use terrain_learn::eval::{evaluate, learning_curve, EvalFrame};
use terrain_learn::model::{default_classes, ClassInfo, Model};
use terrain_learn::self_check::{coverage, coverage_warnings, leave_one_stroke_out, WARN_BELOW};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, LabelImage, Recipe};
use terrain_yardstick::yardstick_report::{plot_lines, Series};

#[derive(Args, Clone)]
pub struct BackboneArgs {
    /// Feature extractor: efficientnet-lite0 (shipped), or paper (needs trained weights).
    #[arg(long, default_value = "efficientnet-lite0")]
    backbone: String,
    /// Backbone weights (.safetensors); default: the shipped EfficientNet-Lite0 blocks.
    #[arg(long)]
    weights: Option<PathBuf>,
}

impl BackboneArgs {
    pub fn load(&self) -> Result<Box<dyn Backbone>> {
        let w = match (&self.weights, self.backbone.as_str()) {
            (Some(w), _) => w.clone(),
            (None, name) => backbone::default_weights_for(name),
        };
        Ok(backbone::by_name(&self.backbone, &w)?)
    }
}

pub(crate) fn load_rgb(p: &Path) -> Result<RgbImage> {
    Ok(image::open(p).with_context(|| format!("reading image {}", p.display()))?.to_rgb8())
}

pub(crate) fn load_mask(p: &Path, w: u32, h: u32) -> Result<GrayImage> {
    let m = image::open(p).with_context(|| format!("reading mask {}", p.display()))?.to_luma8();
    if m.dimensions() != (w, h) {
        bail!("mask {} is {:?}, its image is {w}x{h}", p.display(), m.dimensions());
    }
    Ok(m)
}

fn parse_class(s: &str) -> Result<ClassInfo> {
    let parts: Vec<&str> = s.split(':').collect();
    let [id, name, cost] = parts[..] else { bail!("--class wants ID:NAME:COST, got {s:?}") };
    let (id, cost): (u8, u8) = (id.parse().context("class id")?, cost.parse().context("class cost")?);
    if id == 0 || cost > 100 {
        bail!("class id must be 1-255 (0 is unlabelled) and cost 0-100: {s:?}");
    }
    Ok(ClassInfo { id, name: name.into(), cost })
}

#[derive(Args)]
pub struct TrainArgs {
    #[command(flatten)]
    backbone: BackboneArgs,
    /// Training image; give one --strokes per --image, in order.
    #[arg(long, required = true)]
    image: Vec<PathBuf>,
    /// Stroke mask PNG: 0 unlabelled, otherwise the class id (1 drivable, 2 obstacle, …).
    #[arg(long, required = true)]
    strokes: Vec<PathBuf>,
    /// Extra or renamed classes as ID:NAME:COST (cost 0 free … 100 lethal), e.g. 3:mud:100.
    #[arg(long = "class")]
    classes: Vec<String>,
    /// Warm-start from this model (same backbone and classes): strokes added to it.
    #[arg(long)]
    warm_start: Option<PathBuf>,
    /// Stroked pixels used per class per image, at most.
    #[arg(long, default_value_t = 5000)]
    max_per_class: usize,
    /// regions (superpixels, colour, position, edge-aware smoothing: the default) or pixels
    /// (the paper's head on every pixel's ConvNet feature). With --warm-start, the model's.
    #[arg(long, default_value = "regions", value_parser = |s: &str| Recipe::by_name(s))]
    recipe: Recipe,
    /// Skip the self-check (each stroke left out in turn, a model trained on the others
    /// labelling it: the expected accuracy, and a warning for each class that needs more).
    #[arg(long)]
    no_self_check: bool,
    #[arg(long)]
    out: PathBuf,
}

/// Strokes left out at most by the self-check (the largest): it trains once per stroke.
const SELF_CHECK_STROKES: usize = 24;

/// Samples from image/stroke pairs, the stroked frames described (what the untaught threshold
/// is calibrated on) and their stroke masks (what the self-check leaves out stroke by stroke).
fn gather(
    bb: &dyn Backbone,
    recipe: &Recipe,
    images: &[PathBuf],
    strokes: &[PathBuf],
    max_per_class: usize,
) -> Result<(Samples, Vec<FrameFeatures>, Vec<Vec<u8>>)> {
    if images.len() != strokes.len() {
        bail!("{} --image but {} --strokes", images.len(), strokes.len());
    }
    let bar = Progress::bar(images.len() as u64, "features of the stroked images");
    let (mut samples, mut frames, mut masks) = (Samples::default(), Vec::new(), Vec::new());
    for (i, s) in images.iter().zip(strokes) {
        let img = load_rgb(i)?;
        let mask = load_mask(s, img.width(), img.height())?;
        let frame = FrameFeatures::describe(bb, recipe, img.as_raw(), img.width() as usize, img.height() as usize);
        samples.add_frame(&frame, mask.as_raw(), max_per_class);
        frames.push(frame);
        masks.push(mask.into_raw());
        bar.inc(1);
    }
    bar.finish();
    Ok((samples, frames, masks))
}

pub fn train(a: TrainArgs) -> Result<()> {
    let bb = a.backbone.load()?;
    let warm = a.warm_start.as_deref().map(Model::load).transpose()?;
    if let Some(w) = &warm {
        w.check_backbone(bb.as_ref())?;
    }
    let mut classes = warm.as_ref().map_or_else(default_classes, |w| w.classes.clone());
    for c in &a.classes {
        let c = parse_class(c)?;
        classes.retain(|k| k.id != c.id);
        classes.push(c);
    }
    let recipe = warm.as_ref().map_or(a.recipe, |w| w.recipe.clone());
    let (samples, frames, masks) = gather(bb.as_ref(), &recipe, &a.image, &a.strokes, a.max_per_class)?;
    let t0 = std::time::Instant::now();
    let mut model = Model::fit(bb.as_ref(), &samples, classes, warm.as_ref())?;
    let dt = t0.elapsed();
    // The stroked frames labelled once, every pixel a class: for the untaught threshold, and
    // for the self-check's coverage below.
    let labels: Vec<LabelImage> = frames.iter().map(|f| classify(&model, f, Abstain::default())).collect();
    let labels: Vec<&LabelImage> = labels.iter().collect();
    model.calibrate_untaught_on(&labels);
    model.save(&a.out)?;
    println!(
        "trained ({} recipe) on {} samples of {} image(s) in {:.1} ms; classes {:?}; untaught above novelty {:.2}; wrote {}",
        recipe.name(),
        samples.len(),
        a.image.len(),
        dt.as_secs_f64() * 1e3,
        model.head.classes,
        model.novelty.untaught,
        a.out.display()
    );
    if !a.no_self_check {
        let bar = Progress::bar(0, "self-check: strokes left out");
        let pairs: Vec<(&FrameFeatures, &[u8])> = frames.iter().zip(&masks).map(|(f, m)| (f, m.as_slice())).collect();
        let check =
            leave_one_stroke_out(bb.as_ref(), &pairs, &model.classes, a.max_per_class, SELF_CHECK_STROKES, |d, t| {
                bar.set_length(t as u64);
                bar.set_position(d as u64);
            })?;
        bar.finish();
        match check.expected_accuracy() {
            Some(acc) => println!(
                "self-check: expected accuracy {acc:.3} (each stroke labelled by a model trained without it; {})",
                check
                    .classes
                    .iter()
                    .map(|c| format!(
                        "{} {}/{} strokes {}",
                        model.class(c.class).map_or("?", |k| k.name.as_str()),
                        c.checked,
                        c.strokes,
                        c.accuracy.map_or("–".into(), |v| format!("{v:.3}"))
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            None => println!("self-check: no class has two strokes to check one against the other"),
        }
        let cov = coverage(&model, &labels);
        println!(
            "coverage: {}",
            cov.iter()
                .map(|c| format!(
                    "{} {:.0} % within its strokes' spread",
                    model.class(c.class).map_or("?", |k| k.name.as_str()),
                    c.share() * 100.0
                ))
                .collect::<Vec<_>>()
                .join(", ")
        );
        // Ground of a kind no stroke touched that the model calls drivable: what `suggest
        // --strokes` and the teaching page ask about.
        let painted: Vec<_> = frames.iter().zip(&labels).zip(&masks).map(|((f, &l), m)| (f, l, m.as_slice())).collect();
        if let Some(share) = terrain_learn::kinds::unpainted_share(&model, &painted) {
            println!(
                "unpainted: {:.1} % of the painted image(s) is of a kind no stroke touched and labelled drivable{}",
                100.0 * share,
                if share > 0.0 { ": paint it as what it is (`terrain_nav suggest --strokes` boxes it)" } else { "" }
            );
        }
        for w in check.warnings(&model.classes, WARN_BELOW).into_iter().chain(coverage_warnings(&cov, &model.classes)) {
            println!("warning: {w}");
        }
    }
    Ok(())
}

/// A model, the frames it labels and where: what `classify` and `suggest` share.
#[derive(Args)]
pub(crate) struct LabelArgs {
    #[command(flatten)]
    pub(crate) backbone: BackboneArgs,
    #[arg(long)]
    model: PathBuf,
    /// The frames to label.
    #[arg(long, required = true)]
    pub(crate) image: Vec<PathBuf>,
    /// Where to compute: cpu, gpu (any wgpu adapter, lavapipe included; an error without one)
    /// or auto (a hardware GPU if there is one, else the CPU). Both paths give the same labels.
    #[arg(long, default_value = "auto", value_parser = |s: &str| s.parse::<ComputeChoice>())]
    device: ComputeChoice,
}

impl LabelArgs {
    /// The model and a labeller for it on the device (its backbone checked against the
    /// model's; which path labels is said on stderr).
    pub(crate) fn load(&self) -> Result<(Model, DenseLabeller)> {
        let bb = self.backbone.load()?;
        let model = Model::load(&self.model)?;
        model.check_backbone(bb.as_ref())?;
        let (labeller, path) = DenseLabeller::new(bb, self.device, Backends::PRIMARY)?;
        eprintln!("{path}");
        Ok((model, labeller))
    }
}

#[derive(Args)]
pub struct ClassifyArgs {
    #[command(flatten)]
    labelling: LabelArgs,
    /// Writes <name>_labels.png (class id per pixel; 0 unsure, 255 untaught) and
    /// <name>_overlay.png (green free, red costly, grey unsure, violet untaught).
    #[arg(long)]
    out_dir: PathBuf,
    /// Unsure (label 0) where the winning class's probability is below this.
    #[arg(long, default_value_t = 0.0)]
    min_confidence: f32,
    /// Untaught (label 255) where the novelty (distance to the taught features, 1 = as far
    /// out as the strokes go) exceeds this. Unset: the model's own threshold, calibrated on
    /// the frames it was taught on; `inf`: never.
    #[arg(long)]
    untaught_novelty: Option<f32>,
}

pub fn classify_cmd(a: ClassifyArgs) -> Result<()> {
    let (model, mut labeller) = a.labelling.load()?;
    std::fs::create_dir_all(&a.out_dir)?;
    for p in &a.labelling.image {
        let img = load_rgb(p)?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let t0 = std::time::Instant::now();
        let done = labeller.label(
            &model,
            img.as_raw(),
            w,
            h,
            Abstain {
                min_confidence: a.min_confidence,
                max_novelty: a.untaught_novelty.unwrap_or(model.novelty.untaught),
            },
            false,
        );
        if let Some(why) = &done.fell_back {
            eprintln!("{why}");
        }
        let labels = done.labels;
        let dt = t0.elapsed();
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("image");
        save_png_atomic(
            &GrayImage::from_raw(w as u32, h as u32, labels.label.clone()).unwrap(),
            &a.out_dir.join(format!("{stem}_labels.png")),
        )?;
        let tinted = RgbImage::from_raw(w as u32, h as u32, overlay(img.as_raw(), &labels, &model)).expect("size");
        save_png_atomic(&tinted, &a.out_dir.join(format!("{stem}_overlay.png")))?;
        let untaught = labels.label.iter().filter(|&&l| l == UNTAUGHT).count();
        println!(
            "{}: labelled in {:.0} ms, {:.1} % untaught -> {}/{stem}_labels.png, _overlay.png",
            p.display(),
            dt.as_secs_f64() * 1e3,
            100.0 * untaught as f64 / labels.label.len().max(1) as f64,
            a.out_dir.display()
        );
    }
    Ok(())
}

#[derive(Args)]
pub struct EvalArgs {
    #[command(flatten)]
    backbone: BackboneArgs,
    /// The model to evaluate (or, with --curve, the training image/strokes to grow one from).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Evaluation images and their truth masks (class id per pixel, 0 = not evaluated).
    #[arg(long, required = true)]
    image: Vec<PathBuf>,
    #[arg(long, required = true)]
    truth: Vec<PathBuf>,
    /// Learning curve: train on growing shares of these strokes (with --train-image) and write
    /// IoU against labelled pixels as <out>.csv and <out>.png.
    #[arg(long)]
    curve: Option<PathBuf>,
    #[arg(long)]
    train_image: Vec<PathBuf>,
    #[arg(long)]
    train_strokes: Vec<PathBuf>,
    /// The recipe of the learning curve's models (see `train --recipe`).
    #[arg(long, default_value = "regions", value_parser = |s: &str| Recipe::by_name(s))]
    recipe: Recipe,
}

pub fn eval(a: EvalArgs) -> Result<()> {
    let bb = a.backbone.load()?;
    if a.image.len() != a.truth.len() {
        bail!("{} --image but {} --truth", a.image.len(), a.truth.len());
    }
    let model = a.model.as_deref().map(Model::load).transpose()?;
    if let Some(m) = &model {
        m.check_backbone(bb.as_ref())?;
    }
    let recipe = model.as_ref().map_or(a.recipe.clone(), |m| m.recipe.clone());
    let mut frames = Vec::new();
    for (i, t) in a.image.iter().zip(&a.truth) {
        let img = load_rgb(i)?;
        let truth = load_mask(t, img.width(), img.height())?.into_raw();
        let (width, height) = (img.width() as usize, img.height() as usize);
        frames.push(EvalFrame {
            frame: FrameFeatures::describe(bb.as_ref(), &recipe, img.as_raw(), width, height),
            truth,
        });
    }
    if let Some(model) = &model {
        let s = evaluate(model, &frames);
        println!(
            "accuracy {:.4}; IoU per class: {}",
            s.accuracy,
            s.iou.iter().map(|(c, v)| format!("{c}: {v:.4}")).collect::<Vec<_>>().join(", ")
        );
    }
    if let Some(out) = &a.curve {
        let (all, _, _) = gather(bb.as_ref(), &recipe, &a.train_image, &a.train_strokes, usize::MAX)?;
        let mut classes = default_classes();
        for &l in &all.labels {
            if !classes.iter().any(|k| k.id == l) {
                classes.push(ClassInfo { id: l, name: format!("class {l}"), cost: 100 });
            }
        }
        let bar = Progress::bar(8, "learning curve");
        let rows: Vec<(usize, f64, f64)> =
            learning_curve(bb.as_ref(), &all, &classes, &frames, |d, _| bar.set_position(d as u64))
                .into_iter()
                .map(|p| (p.labelled_pixels, p.scores.mean_iou(), p.scores.accuracy))
                .collect();
        bar.finish();
        write_curve(out, &rows)?;
        for (n, iou, acc) in &rows {
            println!("  {n:>7} labelled pixels: mean IoU {iou:.4}, accuracy {acc:.4}");
        }
        println!(
            "learning curve ({} points) -> {}, {}",
            rows.len(),
            out.with_extension("csv").display(),
            out.with_extension("png").display()
        );
    }
    Ok(())
}

/// The curve as CSV and as a PNG plot (x: labelled pixels, log scale; y: mean IoU and
/// accuracy), both written atomically.
pub fn write_curve(out: &Path, rows: &[(usize, f64, f64)]) -> Result<()> {
    let mut csv = String::from("labelled_pixels,mean_iou,accuracy\n");
    for (n, iou, acc) in rows {
        csv.push_str(&format!("{n},{iou:.5},{acc:.5}\n"));
    }
    write_atomic(&out.with_extension("csv"), csv.as_bytes())?;
    let line = |name: &str, f: fn(&(usize, f64, f64)) -> f64| Series {
        name: name.into(),
        points: rows.iter().map(|r| (r.0.max(1) as f64, f(r), f(r), f(r))).collect(),
    };
    let series = [line("mean IoU over classes", |r| r.1), line("pixel accuracy", |r| r.2)];
    plot_lines(
        &out.with_extension("png"),
        "Learning curve: more labelled pixels, better labels",
        "labelled pixels (log scale)",
        "score on the truth frames",
        &series,
        true,
    )
    .map_err(anyhow::Error::msg)
}
