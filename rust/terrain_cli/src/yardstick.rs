//! `terrain_nav yardstick` (the stroke protocol on real frames with truth, against the
//! colour-texture baseline in the same run) and `terrain_nav truth` (polygons to masks and
//! overlays).

use crate::progress::Progress;
use anyhow::{bail, Context, Result};
use clap::Args;
use image::{GrayImage, RgbImage};
use std::path::PathBuf;
use terrain_core::atomic::{save_png_atomic, write_atomic};
use terrain_learn::Recipe;
use terrain_yardstick::protocol::{self, Method, Options, StrokeSource, Teaching};
use terrain_yardstick::strokes::StrokeParams;
use terrain_yardstick::{polygon_truth, scenes, yardstick_report};

#[derive(Args)]
pub struct YardstickArgs {
    /// Scene folders (frames with NAME.truth, NAME_truth.png or truth/NAME.png), or folders of
    /// them. Strokes go on each scene's first frame, every other frame is scored; a scene of
    /// one frame is stroked on its left half and scored on its right.
    #[arg(required = true)]
    scenes: Vec<PathBuf>,
    #[command(flatten)]
    backbone: crate::learn::BackboneArgs,
    /// Budgets: percent of the stroked frame labelled.
    #[arg(long, default_value = "0.25,0.5,1,2", value_delimiter = ',')]
    budgets: Vec<f64>,
    #[arg(long, default_value = "0,1,2", value_delimiter = ',')]
    seeds: Vec<u64>,
    /// Make strokes with the eval-kit's own make_strokes.py in this folder (python3 with numpy,
    /// scipy and pillow); without it, with terrain_nav's port of the same algorithm.
    #[arg(long)]
    eval_kit: Option<PathBuf>,
    /// Truth ids scored as drivable and as obstacle; others are not scored.
    #[arg(long, default_value = "1", value_delimiter = ',')]
    gt_drivable: Vec<u8>,
    #[arg(long, default_value = "2", value_delimiter = ',')]
    gt_obstacle: Vec<u8>,
    /// The classifier's recipes to measure (regions, pixels).
    #[arg(long, default_value = "regions", value_delimiter = ',')]
    recipe: Vec<String>,
    /// Leave out the colour-texture baseline.
    #[arg(long)]
    no_baseline: bool,
    /// Stroked pixels used per class, at most (as `train --max-per-class`).
    #[arg(long, default_value_t = 5000)]
    max_per_class: usize,
    /// How the strokes are given: one-round (the whole budget on the first frame, the
    /// eval-kit's protocol), two-rounds (half, then half inside the regions the first model
    /// suggests), two-draws (half, then half anywhere by another seed: two rounds' peer),
    /// two-rounds-oracle (half, then half inside round one's mistakes: the most suggestions
    /// could give), two-frames (half on each of the first two frames; scenes of three frames
    /// or more).
    #[arg(long, default_value = "one-round", value_parser = |s: &str| Teaching::by_name(s))]
    teaching: Teaching,
    /// Also run the classifier's self-check (as `train` does) on every cell's strokes and say
    /// how well its expected accuracy foretells the scored mIoU.
    #[arg(long)]
    self_check: bool,
    /// The classifier's novelty threshold (as `classify --untaught-novelty`): pixels above it
    /// are untaught, and scored as obstacle. Unset: each model's own, calibrated on the
    /// stroked frame; `inf` gives every pixel a class.
    #[arg(long)]
    untaught_novelty: Option<f32>,
    /// Where the table, the CSV, the learning curve and the overlays go.
    #[arg(long, default_value = "out/yardstick")]
    out: PathBuf,
}

/// The labels of a frame over it (green drivable, red obstacle), the strokes in full colour,
/// truth disagreements darkened blue.
fn overlay(rgb: &[u8], labels: &[u8], truth: &[u8], strokes: Option<&[u8]>) -> Vec<u8> {
    let mut out = rgb.to_vec();
    for (k, px) in out.chunks_exact_mut(3).enumerate() {
        let tint: [u16; 3] = match labels[k] {
            1 => [40, 220, 60],
            2 => [240, 30, 30],
            terrain_learn::classify::UNTAUGHT => terrain_learn::classify::TINT_UNTAUGHT.map(u16::from),
            _ => [128, 128, 128],
        };
        // Untaught is scored as obstacle.
        let scored_as = if labels[k] == terrain_learn::classify::UNTAUGHT { 2 } else { labels[k] };
        let wrong = matches!(truth[k], 1 | 2) && truth[k] != scored_as;
        for c in 0..3 {
            let v = (px[c] as u16 + tint[c]) / 2;
            px[c] = if wrong {
                if c == 2 {
                    v.max(200) as u8
                } else {
                    (v / 2) as u8
                }
            } else {
                v as u8
            };
        }
        match strokes.map(|s| s[k]) {
            Some(1) => px.copy_from_slice(&[0, 255, 0]),
            Some(2) => px.copy_from_slice(&[255, 0, 255]),
            _ => {}
        }
    }
    out
}

pub fn run(a: YardstickArgs) -> Result<()> {
    if a.budgets.iter().any(|&b| !(b > 0.0 && b <= 50.0)) {
        bail!("--budgets are percent of the frame, in (0, 50]: {:?}", a.budgets);
    }
    let bb = a.backbone.load()?;
    let scenes = scenes::load(&a.scenes)?;
    let mut methods: Vec<Method> = a
        .recipe
        .iter()
        .map(|r| Recipe::by_name(r).map(Method::Classifier).map_err(anyhow::Error::msg))
        .collect::<Result<_>>()?;
    if !a.no_baseline {
        methods.push(Method::ColourTexture);
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let strokes = match &a.eval_kit {
        Some(d) if !d.join("make_strokes.py").is_file() => bail!("{} has no make_strokes.py", d.display()),
        Some(d) => StrokeSource::EvalKit(d.clone()),
        None => StrokeSource::Port(StrokeParams::default()),
    };
    let frames: usize = scenes.iter().map(|s| s.frames.len()).sum();
    let budgets: Vec<f64> = a.budgets.iter().map(|b| b / 100.0).collect();
    // Said first, and kept at the head of table.txt: tables of different modes look alike.
    let run = format!(
        "yardstick: {} scenes, {frames} frames; budgets {:?} % × seeds {:?}; taught in {}; strokes by {}; backbone {}",
        scenes.len(),
        a.budgets,
        a.seeds,
        a.teaching.name(),
        strokes.describe(),
        bb.name()
    );
    println!("{run}");
    let opts = Options {
        budgets,
        seeds: a.seeds.clone(),
        strokes,
        drivable: a.gt_drivable.clone(),
        obstacle: a.gt_obstacle.clone(),
        max_per_class: a.max_per_class,
        teaching: a.teaching,
        self_check: a.self_check,
        untaught_novelty: a.untaught_novelty,
        work_dir: a.out.join("strokes"),
    };
    let bar = Progress::bar(0, "scenes × budgets × seeds");
    let overlays = a.out.join("overlays");
    std::fs::create_dir_all(&overlays)?;
    let mut saved: Result<()> = Ok(());
    let results = protocol::run(
        bb.as_ref(),
        &scenes,
        &methods,
        &opts,
        |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
        |l| {
            // The first method's labels of each scene's first scored frame, seed 0 of each budget.
            if l.method != 0 || l.seed != opts.seeds[0] || l.frame != l.task.scored[0] || saved.is_err() {
                return;
            }
            let f = &l.scene.frames[l.frame];
            let strokes = l.strokes;
            let img = RgbImage::from_raw(f.width as u32, f.height as u32, overlay(&f.rgb, l.labels, &f.truth, strokes))
                .expect("size");
            saved = save_png_atomic(
                &img,
                &overlays.join(format!("{}_{}pct_seed{}.png", l.scene.name, l.budget * 100.0, l.seed)),
            )
            .map_err(Into::into);
        },
    )?;
    bar.finish();
    saved?;
    let text = yardstick_report::table(&results);
    print!("{text}");
    let write = |name: &str, body: &str| write_atomic(&a.out.join(name), body.as_bytes());
    write("table.txt", &format!("{run}\n{text}"))?;
    write("cells.csv", &yardstick_report::csv(&results))?;
    let curve = a.out.join("learning_curve.png");
    yardstick_report::plot(
        &results,
        &curve,
        &format!("Strokes on one real frame per scene ({} scenes, seeds {:?})", scenes.len(), a.seeds),
    )
    .map_err(anyhow::Error::msg)?;
    println!("wrote {}/{{table.txt, cells.csv, learning_curve.png}} and overlays/", a.out.display());
    Ok(())
}

#[derive(Args)]
pub struct TruthArgs {
    /// Scene folders (or folders of them) with NAME.truth polygon files beside the frames.
    #[arg(required = true)]
    scenes: Vec<PathBuf>,
    /// Writes <scene>/<frame>.png (the class-id mask, as the eval-kit reads truth) and
    /// <scene>/<frame>_overlay.png (the frame tinted by it, to check the polygons).
    #[arg(long)]
    out: PathBuf,
    /// Overlays of frames at least 640 px wide are shrunk this many times (box average).
    #[arg(long, default_value_t = 1)]
    shrink: usize,
}

pub fn truth_cmd(a: TruthArgs) -> Result<()> {
    let scenes = scenes::load(&a.scenes)?;
    for s in &scenes {
        let dir = a.out.join(&s.name);
        std::fs::create_dir_all(&dir)?;
        for f in &s.frames {
            save_png_atomic(
                &GrayImage::from_raw(f.width as u32, f.height as u32, f.truth.clone()).expect("size"),
                &dir.join(format!("{}.png", f.name)),
            )?;
            let o = polygon_truth::overlay(&f.rgb, &f.truth, f.width);
            let n = if f.width >= 640 { a.shrink.max(1) } else { 1 };
            let (o, w, h) = if n > 1 {
                terrain_features::backbone::shrink(&o, f.width, f.height, n)
            } else {
                (o, f.width, f.height)
            };
            save_png_atomic(
                &RgbImage::from_raw(w as u32, h as u32, o).expect("size"),
                &dir.join(format!("{}_overlay.png", f.name)),
            )?;
        }
        println!("{}: {} frames -> {}", s.name, s.frames.len(), dir.display());
    }
    Ok(())
}
