//! Dense labels, by the model's recipe:
//! - pixels (the paper's): the head and novelty on every backbone cell, then per-pixel
//!   probabilities by bilinear upsampling of the cell probabilities (and novelty), argmax per
//!   pixel;
//! - regions: the head and novelty on every superpixel's descriptor, the probabilities smoothed
//!   between touching segments of like colour, and each pixel given its segment's.

use crate::frame::{FrameFeatures, Regions};
use crate::model::Model;
use crate::recipe::{Recipe, RegionRecipe};
use crate::superpixels::Superpixels;
use rayon::prelude::*;
use std::mem::MaybeUninit;
use terrain_features::backbone::FeatureGrid;

/// Class id 0 in a label image: taught-like, but too uncertain between the classes to say.
pub const UNKNOWN: u8 = 0;
/// Class id 255 in a label image: like nothing taught (novelty above the threshold). Its own
/// answer, not a guess: a robot must not read ground it was never shown as drivable.
pub const UNTAUGHT: u8 = 255;

#[derive(Debug, Clone)]
pub struct LabelImage {
    pub width: usize,
    pub height: usize,
    /// Class id per pixel: [`UNTAUGHT`] where novelty is above the threshold, else
    /// [`UNKNOWN`] where the model is unsure.
    pub label: Vec<u8>,
    /// Probability of the chosen class (before abstaining).
    pub confidence: Vec<f32>,
    /// Per class (in `Model::head.classes` order), its probability per pixel.
    pub probabilities: Vec<Vec<f32>>,
    pub novelty: Vec<f32>,
}

/// The least novelty above which a pixel is untaught: the floor of every model's calibrated
/// threshold ([`Model::calibrate_untaught`]) and the threshold of model files older than it.
/// Novelty is in units of the taught samples' own spread (1 = as far out as the strokes go, see
/// [`crate::novelty`]). On the real-frame yardstick a fixed 1.5 marked a third of the pixels at
/// the smallest budget, 3 none (docs/classifier.md).
pub const DEFAULT_UNTAUGHT_NOVELTY: f32 = 2.0;

/// When not to name a class: above `max_novelty` a pixel is [`UNTAUGHT`]; otherwise, below
/// `min_confidence`, [`UNKNOWN`].
#[derive(Debug, Clone, Copy)]
pub struct Abstain {
    pub min_confidence: f32,
    pub max_novelty: f32,
}

impl Abstain {
    /// The model's own: untaught above its calibrated threshold, every other pixel a class.
    pub fn of(model: &Model) -> Abstain {
        Abstain { min_confidence: 0.0, max_novelty: model.novelty.untaught }
    }

    /// The label of a pixel (or segment) whose best class is `class` at probability
    /// `confidence`, with `novelty`: the one rule every path (regions, pixels, GPU) follows.
    pub fn label(&self, class: u8, confidence: f32, novelty: f32) -> u8 {
        if novelty > self.max_novelty {
            UNTAUGHT
        } else if confidence < self.min_confidence {
            UNKNOWN
        } else {
            class
        }
    }
}

impl Default for Abstain {
    fn default() -> Self {
        Abstain { min_confidence: 0.0, max_novelty: f32::INFINITY }
    }
}

/// Labels a frame described under the model's recipe (see [`FrameFeatures::new`]).
pub fn classify(model: &Model, frame: &FrameFeatures, abstain: Abstain) -> LabelImage {
    match &model.recipe {
        Recipe::Regions(r) => classify_regions(model, &frame.regions_for(r), frame.width, frame.height, abstain, r),
        Recipe::Pixels => classify_pixels(model, &frame.grid, frame.width, frame.height, abstain),
    }
}

fn classify_regions(
    model: &Model,
    regions: &Regions,
    width: usize,
    height: usize,
    abstain: Abstain,
    recipe: &RegionRecipe,
) -> LabelImage {
    let (k, n, d) = (model.head.classes.len(), regions.count(), regions.dim);
    let novelty_seg = model.novelty.score_all(&model.head, &regions.descriptors, d);
    let mut probs = vec![0.0f32; n * k];
    probs.par_chunks_mut(k).enumerate().for_each_init(
        || Vec::with_capacity(k),
        |p, (s, out)| {
            model.head.probabilities(regions.descriptor(s), p);
            out.copy_from_slice(p);
        },
    );
    crate::smooth::smooth(regions, &mut probs, k, recipe.smoothing, recipe.smoothing_colour, recipe.feature_scale);
    // Per segment: label and confidence, then every pixel takes its segment's.
    let (labels, confidence): (Vec<u8>, Vec<f32>) = (0..n)
        .map(|s| {
            let p = &probs[s * k..(s + 1) * k];
            let (best, &conf) = p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).expect("a model has classes");
            (abstain.label(model.head.classes[best], conf, novelty_seg[s]), conf)
        })
        .unzip();
    let per_class: Vec<Vec<f32>> = (0..k).map(|c| (0..n).map(|s| probs[s * k + c]).collect()).collect();
    let mut tables = vec![confidence.as_slice(), novelty_seg.as_slice()];
    tables.extend(per_class.iter().map(Vec::as_slice));
    let (label, mut planes) = segment_planes(&regions.superpixels, width, height, &labels, &tables);
    let probabilities = planes.split_off(2);
    let novelty = planes.pop().expect("the novelty plane");
    let confidence = planes.pop().expect("the confidence plane");
    LabelImage { width, height, label, confidence, probabilities, novelty }
}

/// One band of rows of [`segment_planes`]' images, not yet written: the label image's, then
/// each value image's.
type Band<'a> = (&'a mut [MaybeUninit<u8>], Vec<&'a mut [MaybeUninit<f32>]>);

/// Images in which every frame pixel takes its segment's value: `labels[s]` in the first, and
/// `tables[i][s]` in the i-th of the others. Bands of rows are filled in parallel; frame rows
/// that lie in the same working row (`factor` of them) have the same segments, so within a
/// band each working row's frame row is built once, by lookup (each frame column's working
/// column found once), and copied to the rest. Every value is written once, none zeroed first.
fn segment_planes(
    sp: &Superpixels,
    width: usize,
    height: usize,
    labels: &[u8],
    tables: &[&[f32]],
) -> (Vec<u8>, Vec<Vec<f32>>) {
    let n = width * height;
    let columns: Vec<usize> = (0..width).map(|u| sp.work_pixel(u, 0)).collect();
    let band_rows = sp.factor.max(1) * 8;
    let band = (width * band_rows).max(1);
    let mut label: Vec<u8> = Vec::with_capacity(n);
    let mut planes: Vec<Vec<f32>> = tables.iter().map(|_| Vec::with_capacity(n)).collect();
    {
        let mut plane_bands: Vec<_> = planes.iter_mut().map(|p| p.spare_capacity_mut()[..n].chunks_mut(band)).collect();
        let bands: Vec<Band> = label.spare_capacity_mut()[..n]
            .chunks_mut(band)
            .map(|l| (l, plane_bands.iter_mut().map(|b| b.next().expect("as many bands")).collect()))
            .collect();
        bands.into_par_iter().enumerate().for_each(|(b, (label, mut planes))| {
            let mut built = None;
            for (r, v) in (b * band_rows..((b + 1) * band_rows).min(height)).enumerate() {
                let (work_row, at) = (sp.work_pixel(0, v), r * width);
                if built == Some(work_row) {
                    label.copy_within(at - width..at, at);
                    planes.iter_mut().for_each(|p| p.copy_within(at - width..at, at));
                    continue;
                }
                built = Some(work_row);
                let segments = &sp.label[work_row..];
                for (o, &c) in label[at..at + width].iter_mut().zip(&columns) {
                    o.write(labels[segments[c] as usize]);
                }
                for (plane, table) in planes.iter_mut().zip(tables) {
                    for (o, &c) in plane[at..at + width].iter_mut().zip(&columns) {
                        o.write(table[segments[c] as usize]);
                    }
                }
            }
        });
    }
    // SAFETY: the bands cover all n values of every image, and each row of a band is written
    // whole, by lookup or by copying the band's previous row.
    unsafe {
        label.set_len(n);
        planes.iter_mut().for_each(|p| p.set_len(n));
    }
    (label, planes)
}

/// The paper's per-pixel labels from the backbone's grid (bilinear between cells).
pub fn classify_pixels(model: &Model, grid: &FeatureGrid, width: usize, height: usize, abstain: Abstain) -> LabelImage {
    let k = model.head.classes.len();
    let cells = grid.rows * grid.cols;
    // Per cell, flat: k probabilities, then novelty.
    let novelty_cells = model.novelty.score_all(&model.head, &grid.data, grid.dim);
    let mut per_cell = vec![0.0f32; cells * (k + 1)];
    per_cell.par_chunks_mut(k + 1).enumerate().for_each_init(
        || Vec::with_capacity(k),
        |p, (c, out)| {
            model.head.probabilities(&grid.data[c * grid.dim..(c + 1) * grid.dim], p);
            out[..k].copy_from_slice(p);
            out[k] = novelty_cells[c];
        },
    );
    // Each column's and row's cells and weights once; per pixel the same sums, in the same
    // order, as `FeatureGrid::bilinear` gives (the GPU path is held to these labels exactly).
    let columns: Vec<_> = (0..width).map(|u| grid.axis(u as f32, grid.cols)).collect();
    let mut interleaved = vec![0.0f32; width * height * k];
    let mut novelty = vec![0.0f32; width * height];
    let mut label = vec![UNKNOWN; width * height];
    let mut confidence = vec![0.0f32; width * height];
    interleaved
        .par_chunks_mut(width * k)
        .zip(novelty.par_chunks_mut(width))
        .zip(label.par_chunks_mut(width))
        .zip(confidence.par_chunks_mut(width))
        .enumerate()
        .for_each(|(v, (((probs, novelty), label), confidence))| {
            let row = grid.axis(v as f32, grid.rows);
            let mut acc = vec![0.0f32; k + 1];
            for (u, &column) in columns.iter().enumerate() {
                acc.iter_mut().for_each(|a| *a = 0.0);
                for (cell, w) in FeatureGrid::corners(grid.cols, column, row) {
                    acc.iter_mut().zip(&per_cell[cell * (k + 1)..(cell + 1) * (k + 1)]).for_each(|(a, p)| *a += w * p);
                }
                let (best, &p) = acc[..k].iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
                probs[u * k..(u + 1) * k].copy_from_slice(&acc[..k]);
                novelty[u] = acc[k];
                confidence[u] = p;
                label[u] = abstain.label(model.head.classes[best], p, acc[k]);
            }
        });
    let probabilities = (0..k).map(|c| interleaved.iter().skip(c).step_by(k).copied().collect()).collect();
    LabelImage { width, height, label, confidence, probabilities, novelty }
}

/// Overlay tints: the paper's figures' green (free: cost < 50) and red (costly), grey where the
/// model is unsure, and violet where nothing like the pixel was taught (one table for the CLI,
/// the classifier node and the teaching page).
pub const TINT_FREE: [u8; 3] = [30, 200, 60];
pub const TINT_COSTLY: [u8; 3] = [230, 30, 30];
pub const TINT_UNSURE: [u8; 3] = [128, 128, 128];
pub const TINT_UNTAUGHT: [u8; 3] = [170, 60, 230];

/// The overlay over interleaved RGB, each pixel half its colour and half its label's tint.
pub fn overlay(rgb: &[u8], labels: &LabelImage, model: &Model) -> Vec<u8> {
    let mut out = rgb.to_vec();
    for (i, px) in out.chunks_exact_mut(3).enumerate() {
        let tint = match labels.label[i] {
            UNKNOWN => TINT_UNSURE,
            UNTAUGHT => TINT_UNTAUGHT,
            id => match model.class(id).map(|c| c.cost) {
                Some(c) if c < 50 => TINT_FREE,
                _ => TINT_COSTLY,
            },
        };
        for k in 0..3 {
            px[k] = ((px[k] as u16 + tint[k] as u16) / 2) as u8;
        }
    }
    out
}
