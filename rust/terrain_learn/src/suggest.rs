//! Where to paint next (#36): the regions of labelled frames the model has never seen the like
//! of (novelty beyond what the strokes cover) or is least sure of (low probability of the class
//! it chose), ranked, so an operator's next strokes go where they teach the most.
//!
//! Novelty is in units of the strokes' own spread (1 = as far from the nearest taught feature
//! as the taught pixels themselves go, `crate::novelty`), so one threshold holds for every model.
//! Pixels are pooled into blocks before regions are grown, so a region is a patch of ground a
//! brush can cover, not a speckle.

use crate::classify::LabelImage;

/// Why a region is suggested.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Why {
    /// Its appearance is like nothing taught (novelty above [`SuggestParams::untaught_above`]).
    Untaught,
    /// Taught ground, but the model cannot tell which class (confidence below
    /// [`SuggestParams::unsure_below`]).
    Unsure,
}

impl Why {
    pub fn name(self) -> &'static str {
        match self {
            Why::Untaught => "untaught",
            Why::Unsure => "unsure",
        }
    }
}

/// One suggested region of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Suggestion {
    /// Index of the frame in the slice given to [`suggest`].
    pub frame: usize,
    pub why: Why,
    /// Pixels the region covers (whole blocks).
    pub pixels: usize,
    /// Its bounding box, `(x0, y0, x1, y1)` [px], x1 and y1 exclusive.
    pub bbox: (usize, usize, usize, usize),
    /// The flagged pixel nearest its blocks' centroid [px]: where to look first.
    pub centre: (usize, usize),
    /// The rank key: pixels × mean severity (untaught: novelty over the threshold, at most 4;
    /// unsure: how far the confidence falls below its threshold, over that threshold).
    pub score: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuggestParams {
    /// Novelty above this is untaught (1 = the strokes' own spread).
    pub untaught_above: f32,
    /// Confidence below this is unsure.
    pub unsure_below: f32,
    /// Side of the blocks pixels are pooled into [px]; a block is flagged when half its pixels are.
    pub block_px: usize,
    /// Regions smaller than this share of their frame are not suggested.
    pub min_share: f64,
    /// How many regions to return, best first.
    pub top: usize,
}

impl Default for SuggestParams {
    fn default() -> Self {
        // 1.5: the novelty the classifier's self-labelling already treats as "not sure".
        SuggestParams { untaught_above: 1.5, unsure_below: 0.7, block_px: 8, min_share: 0.002, top: 5 }
    }
}

/// A pixel's severity and reason, if it is flagged.
fn flag(labels: &LabelImage, i: usize, p: &SuggestParams) -> Option<(Why, f64)> {
    let novelty = labels.novelty[i];
    if novelty.is_nan() || novelty > p.untaught_above {
        let excess = if novelty.is_finite() { (novelty / p.untaught_above) as f64 } else { 4.0 };
        return Some((Why::Untaught, excess.min(4.0)));
    }
    let confidence = labels.confidence[i];
    (confidence < p.unsure_below).then(|| (Why::Unsure, ((p.unsure_below - confidence) / p.unsure_below) as f64))
}

/// The regions of `frames` to paint next, best first, at most `p.top`.
pub fn suggest(frames: &[&LabelImage], p: &SuggestParams) -> Vec<Suggestion> {
    let mut all: Vec<Suggestion> = frames.iter().enumerate().flat_map(|(k, l)| regions(k, l, p)).collect();
    all.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.frame.cmp(&b.frame)).then(a.bbox.cmp(&b.bbox)));
    all.truncate(p.top);
    all
}

/// Block state: its reason (the majority's, untaught winning ties), flagged pixel count and
/// summed severity.
#[derive(Clone, Copy)]
struct Block {
    why: Option<Why>,
    pixels: usize,
    severity: f64,
}

fn regions(frame: usize, l: &LabelImage, p: &SuggestParams) -> Vec<Suggestion> {
    let b = p.block_px.max(1);
    let (bw, bh) = (l.width.div_ceil(b), l.height.div_ceil(b));
    let mut blocks = vec![Block { why: None, pixels: 0, severity: 0.0 }; bw * bh];
    for (bi, block) in blocks.iter_mut().enumerate() {
        let (bx, by) = (bi % bw, bi / bw);
        let (mut untaught, mut unsure, mut sev_untaught, mut sev_unsure, mut area) = (0, 0, 0.0, 0.0, 0);
        for y in by * b..((by + 1) * b).min(l.height) {
            for x in bx * b..((bx + 1) * b).min(l.width) {
                area += 1;
                match flag(l, y * l.width + x, p) {
                    Some((Why::Untaught, s)) => (untaught, sev_untaught) = (untaught + 1, sev_untaught + s),
                    Some((Why::Unsure, s)) => (unsure, sev_unsure) = (unsure + 1, sev_unsure + s),
                    None => {}
                }
            }
        }
        if 2 * (untaught + unsure) >= area.max(1) {
            *block = if untaught >= unsure {
                Block { why: Some(Why::Untaught), pixels: area, severity: sev_untaught / untaught as f64 }
            } else {
                Block { why: Some(Why::Unsure), pixels: area, severity: sev_unsure / unsure as f64 }
            };
        }
    }
    // Regions: 4-connected blocks of one reason.
    let mut out = Vec::new();
    let min_pixels = (p.min_share * (l.width * l.height) as f64).ceil() as usize;
    for (why, members) in crate::flood::runs(bw, blocks.len(), false, |i| blocks[i].why) {
        let pixels: usize = members.iter().map(|&i| blocks[i].pixels).sum();
        if pixels < min_pixels.max(1) {
            continue;
        }
        let severity: f64 = members.iter().map(|&i| blocks[i].severity * blocks[i].pixels as f64).sum();
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        let (mut cx, mut cy) = (0.0, 0.0);
        for &i in &members {
            let (bx, by) = (i % bw, i / bw);
            (x0, y0) = (x0.min(bx * b), y0.min(by * b));
            (x1, y1) = (x1.max(((bx + 1) * b).min(l.width)), y1.max(((by + 1) * b).min(l.height)));
            cx += (bx * b) as f64 + b as f64 / 2.0;
            cy += (by * b) as f64 + b as f64 / 2.0;
        }
        let n = members.len() as f64;
        // The member block nearest the centroid: a region bent round an obstacle keeps its
        // centre on itself.
        let (cx, cy) = (cx / n, cy / n);
        let nearest = members
            .iter()
            .map(|&i| ((i % bw) * b + b / 2, (i / bw) * b + b / 2))
            .min_by(|a, c| {
                let d = |q: &(usize, usize)| (q.0 as f64 - cx).powi(2) + (q.1 as f64 - cy).powi(2);
                d(a).total_cmp(&d(c))
            })
            .expect("a region has a block");
        let centre = (nearest.0.min(l.width - 1), nearest.1.min(l.height - 1));
        out.push(Suggestion { frame, why, pixels, bbox: (x0, y0, x1, y1), centre, score: severity });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 64×48 frame, every pixel taught and sure, but for the rectangles given.
    fn frame(untaught: (usize, usize, usize, usize), unsure: (usize, usize, usize, usize)) -> LabelImage {
        let (w, h) = (64, 48);
        let inside = |r: (usize, usize, usize, usize), x: usize, y: usize| x >= r.0 && x < r.2 && y >= r.1 && y < r.3;
        let mut l = LabelImage {
            width: w,
            height: h,
            label: vec![1; w * h],
            confidence: vec![0.95; w * h],
            probabilities: vec![],
            novelty: vec![0.5; w * h],
        };
        for y in 0..h {
            for x in 0..w {
                if inside(untaught, x, y) {
                    l.novelty[y * w + x] = 3.0;
                }
                if inside(unsure, x, y) {
                    l.confidence[y * w + x] = 0.5;
                }
            }
        }
        l
    }

    #[test]
    fn untaught_and_unsure_ground_is_found_ranked_and_boxed() {
        let l = frame((8, 8, 32, 24), (40, 32, 56, 40));
        // A lone unsure pixel is no region.
        let mut l2 = frame((0, 0, 0, 0), (0, 0, 0, 0));
        l2.confidence[5 * 64 + 5] = 0.1;
        let s = suggest(&[&l, &l2], &SuggestParams::default());
        assert_eq!(s.len(), 2, "{s:?}");
        assert_eq!((s[0].frame, s[0].why, s[0].bbox, s[0].pixels), (0, Why::Untaught, (8, 8, 32, 24), 24 * 16));
        assert_eq!((s[1].why, s[1].bbox, s[1].pixels), (Why::Unsure, (40, 32, 56, 40), 16 * 8));
        assert!(s[0].score > s[1].score);
        let (cx, cy) = s[0].centre;
        assert!((8..32).contains(&cx) && (8..24).contains(&cy), "{:?}", s[0].centre);
        // Nothing flagged: nothing to suggest; and `top` cuts the list.
        assert!(suggest(&[&l2], &SuggestParams::default()).is_empty());
        assert_eq!(suggest(&[&l], &SuggestParams { top: 1, ..Default::default() }).len(), 1);
    }
}
