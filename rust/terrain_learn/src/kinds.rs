//! Kinds of ground no stroke touched (#36): the stroked frame's segments clustered by appearance
//! (k-means on their descriptors, standardised as the head does); a cluster that holds no
//! stroked segment is a kind the operator never painted. Novelty cannot find these: they are in
//! the very frame the untaught threshold is calibrated on, so they set it above themselves
//! (docs/classifier.md, "Obstacles the strokes left out"). As a kind they stand out, being whole
//! regions rather than a far tail of a distance, so they are what the teaching page asks about.

use crate::classify::LabelImage;
use crate::frame::{FrameFeatures, Regions};
use crate::head::Head;
use crate::model::Model;
use crate::novelty::dist2;

/// How many kinds a frame is split into. Measured on the real frames' omitted obstacles
/// (docs/classifier.md): 8 merged the left-out obstacle into painted kinds, 16 kept it apart.
pub const KINDS: usize = 16;
/// k-means rounds: the assignment has settled by then on every frame measured.
const ROUNDS: usize = 15;

/// Per segment of `regions`, whether it lies in a kind (one of `kinds` clusters) that no
/// segment touched by `strokes` (the frame's class ids per pixel, 0 none) belongs to. Clusters
/// start from the farthest-point rule (the first the largest segment), so the result depends
/// only on the frame and the strokes. No strokes: every segment is unstroked.
pub fn unstroked_kinds(regions: &Regions, head: &Head, strokes: &[u8], width: usize, kinds: usize) -> Vec<bool> {
    let (n, d) = (regions.count(), regions.dim);
    if n == 0 {
        return Vec::new();
    }
    let z: Vec<Vec<f32>> = (0..n).map(|s| head.standardised(regions.descriptor(s))).collect();
    let k = kinds.clamp(1, n);
    // Farthest-point start: the largest segment, then each next the segment farthest from all
    // chosen so far.
    let first = (0..n).max_by(|&a, &b| regions.size[a].total_cmp(&regions.size[b])).expect("n > 0");
    let mut centres = vec![z[first].clone()];
    let mut near: Vec<f32> = z.iter().map(|v| dist2(v, &centres[0])).collect();
    while centres.len() < k {
        let far = (0..n).max_by(|&a, &b| near[a].total_cmp(&near[b])).expect("n > 0");
        if near[far] <= 0.0 {
            break;
        }
        centres.push(z[far].clone());
        for (s, v) in z.iter().enumerate() {
            near[s] = near[s].min(dist2(v, &centres[centres.len() - 1]));
        }
    }
    // Each centre's distance computed once (the first of equals wins, as before).
    let nearest = |v: &[f32], centres: &[Vec<f32>]| {
        centres.iter().map(|c| dist2(v, c)).enumerate().min_by(|a, b| a.1.total_cmp(&b.1)).expect("k > 0").0
    };
    let mut of: Vec<usize> = z.iter().map(|v| nearest(v, &centres)).collect();
    for _ in 0..ROUNDS {
        // Centres: size-weighted means, so a kind is what covers the frame, not what is cut
        // into many small segments.
        let mut sum = vec![vec![0.0f64; d]; centres.len()];
        let mut weight = vec![0.0f64; centres.len()];
        for (s, &c) in of.iter().enumerate() {
            let w = regions.size[s].max(1.0) as f64;
            weight[c] += w;
            for (a, &v) in sum[c].iter_mut().zip(&z[s]) {
                *a += w * v as f64;
            }
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            if weight[c] > 0.0 {
                for (x, a) in centre.iter_mut().zip(&sum[c]) {
                    *x = (a / weight[c]) as f32;
                }
            }
        }
        let next: Vec<usize> = z.iter().map(|v| nearest(v, &centres)).collect();
        if next == of {
            break;
        }
        of = next;
    }
    let mut touched = vec![false; centres.len()];
    for (p, &c) in strokes.iter().enumerate() {
        if c != 0 {
            touched[of[regions.superpixels.at(p % width, p / width) as usize]] = true;
        }
    }
    of.iter().map(|&c| !touched[c]).collect()
}

/// The pixels of a painted frame that lie in a kind no stroke touched and that `model` labels
/// as a class of cost 0: ground the robot would drive on that the operator never said anything
/// about, what the teaching page asks about. (Unpainted kinds labelled costly are left out: the
/// robot already keeps off them, and on the real frames' omitted obstacles asking about every
/// kind left more of the obstacle drivable after the operator's next round, docs/classifier.md.)
/// `None` under the pixels recipe, which has no segments to cluster.
pub fn unpainted(model: &Model, frame: &FrameFeatures, labels: &LabelImage, strokes: &[u8]) -> Option<Vec<bool>> {
    let regions = frame.regions.as_ref()?;
    let unstroked = unstroked_kinds(regions, &model.head, strokes, frame.width, KINDS);
    let free: Vec<u8> = model.classes.iter().filter(|c| c.cost == 0).map(|c| c.id).collect();
    let w = frame.width;
    Some(
        (0..w * frame.height)
            .map(|p| unstroked[regions.superpixels.at(p % w, p / w) as usize] && free.contains(&labels.label[p]))
            .collect(),
    )
}

/// The share of the painted frames' pixels that is [`unpainted`], over `(frame, its labels, its
/// strokes)`: what `train` reports. `None` when no frame has segments (the pixels recipe).
pub fn unpainted_share(model: &Model, painted: &[(&FrameFeatures, &LabelImage, &[u8])]) -> Option<f64> {
    let masks: Vec<Vec<bool>> = painted.iter().filter_map(|(f, l, s)| unpainted(model, f, l, s)).collect();
    share_of(&masks.iter().map(Vec::as_slice).collect::<Vec<_>>())
}

/// The share of the pixels of `masks` (each a frame's [`unpainted`]) that is unpainted; `None`
/// for no pixels.
pub fn share_of(masks: &[&[bool]]) -> Option<f64> {
    let all: usize = masks.iter().map(|m| m.len()).sum();
    (all > 0).then(|| masks.iter().map(|m| m.iter().filter(|&&x| x).count()).sum::<usize>() as f64 / all as f64)
}
