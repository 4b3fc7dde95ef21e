//! `terrain_nav suggest`: where to paint next. Labels each image with the model, ranks the
//! regions it has never seen the like of or is least sure of (`terrain_learn::suggest`), prints
//! them best first and writes `<name>_suggest.png`: the image with each region boxed and
//! numbered by rank (magenta untaught, cyan unpainted, yellow unsure).

use crate::learn::{load_mask, load_rgb, LabelArgs};
use anyhow::Result;
use clap::Args;
use image::RgbImage;
use std::path::PathBuf;
use terrain_core::atomic::save_png_atomic;
use terrain_learn::classify::{Abstain, LabelImage};
use terrain_learn::suggest::{suggest, Looked, SuggestParams, Suggestion, Why};

#[derive(Args)]
pub struct SuggestArgs {
    /// The model, and the frames to look at (the one being taught and other recent ones).
    #[command(flatten)]
    labelling: LabelArgs,
    /// Writes <name>_suggest.png per image.
    #[arg(long)]
    out_dir: PathBuf,
    /// How many regions, best first, over all the images.
    #[arg(long, default_value_t = SuggestParams::default().top)]
    top: usize,
    /// Novelty above this is untaught (1 = as far out as the strokes themselves go).
    #[arg(long, default_value_t = SuggestParams::default().untaught_above)]
    untaught_above: f32,
    /// Confidence below this is unsure.
    #[arg(long, default_value_t = SuggestParams::default().unsure_below)]
    unsure_below: f32,
    /// The stroke masks the model was taught with, one per --image in order (fewer: the
    /// remaining images were not painted). On a painted image, ground the model calls drivable
    /// in a kind no stroke touched is suggested too ("unpainted"), its kinds found in the
    /// description it is labelled from.
    #[arg(long)]
    strokes: Vec<PathBuf>,
}

/// `img` with each suggestion of its frame boxed, 3 px wide, and its rank as that many dots.
fn picture(img: &RgbImage, frame: usize, ranked: &[Suggestion]) -> RgbImage {
    let mut out = img.clone();
    let (w, h) = (out.width() as usize, out.height() as usize);
    let mut put = |x: usize, y: usize, c: [u8; 3]| {
        if x < w && y < h {
            out.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    };
    for (rank, s) in ranked.iter().enumerate().filter(|(_, s)| s.frame == frame) {
        let colour = match s.why {
            Why::Untaught => [230, 0, 230],
            Why::Unpainted => [0, 200, 255],
            Why::Unsure => [250, 220, 0],
        };
        let (x0, y0, x1, y1) = s.bbox;
        for t in 0..3 {
            for x in x0..x1 {
                put(x, y0 + t, colour);
                put(x, y1.saturating_sub(1 + t), colour);
            }
            for y in y0..y1 {
                put(x0 + t, y, colour);
                put(x1.saturating_sub(1 + t), y, colour);
            }
        }
        for dot in 0..=rank {
            for dy in 0..4 {
                for dx in 0..4 {
                    put(x0 + 6 + dot * 7 + dx, y0 + 6 + dy, colour);
                }
            }
        }
    }
    out
}

pub fn run(a: SuggestArgs) -> Result<()> {
    let (model, mut labeller) = a.labelling.load()?;
    std::fs::create_dir_all(&a.out_dir)?;
    if a.strokes.len() > a.labelling.image.len() {
        anyhow::bail!("{} --strokes for {} --image", a.strokes.len(), a.labelling.image.len());
    }
    // A painted image is described as it is labelled (on `--device`): its segments are what the
    // kinds are clustered from.
    let mut images = Vec::new();
    let mut labels: Vec<LabelImage> = Vec::new();
    let mut unpainted: Vec<Option<Vec<bool>>> = Vec::new();
    for (k, p) in a.labelling.image.iter().enumerate() {
        let img = load_rgb(p)?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let painted = a.strokes.get(k).map(|s| load_mask(s, img.width(), img.height())).transpose()?;
        let done = labeller.label(&model, img.as_raw(), w, h, Abstain::default(), painted.is_some());
        let u = match (painted, &done.frame) {
            (Some(strokes), Some(frame)) => {
                let u = terrain_learn::kinds::unpainted(&model, frame, &done.labels, strokes.as_raw());
                if u.is_none() {
                    eprintln!(
                        "{}: the {} recipe has no segments to find kinds in; --strokes unused",
                        p.display(),
                        model.recipe.name()
                    );
                }
                u
            }
            _ => None,
        };
        unpainted.push(u);
        labels.push(done.labels);
        images.push(img);
    }
    let params = SuggestParams {
        top: a.top,
        untaught_above: a.untaught_above,
        unsure_below: a.unsure_below,
        ..Default::default()
    };
    let looked: Vec<Looked> =
        labels.iter().zip(&unpainted).map(|(labels, u)| Looked { labels, unpainted: u.as_deref() }).collect();
    let ranked = suggest(&looked, &params);
    if ranked.is_empty() {
        println!(
            "nothing to suggest: every region is taught and sure (novelty ≤ {}, confidence ≥ {})",
            params.untaught_above, params.unsure_below
        );
    }
    for (rank, s) in ranked.iter().enumerate() {
        let (w, h) = (labels[s.frame].width, labels[s.frame].height);
        println!(
            "{}. {}: {}, {:.1} % of the frame, box ({}, {})-({}, {}), look at ({}, {})",
            rank + 1,
            a.labelling.image[s.frame].display(),
            s.why.name(),
            100.0 * s.pixels as f64 / (w * h) as f64,
            s.bbox.0,
            s.bbox.1,
            s.bbox.2,
            s.bbox.3,
            s.centre.0,
            s.centre.1
        );
    }
    for (k, (p, img)) in a.labelling.image.iter().zip(&images).enumerate() {
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("image");
        save_png_atomic(&picture(img, k, &ranked), &a.out_dir.join(format!("{stem}_suggest.png")))?;
    }
    Ok(())
}
