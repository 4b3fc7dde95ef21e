//! Where to paint next (#36): the regions of labelled frames the model has never seen the like
//! of (novelty beyond what the strokes cover), calls drivable on a painted frame though no
//! stroke touched their kind ([`crate::kinds`]: what novelty cannot see, the stroked frame
//! being what it is calibrated on), or is least sure of (low probability of the class it
//! chose), ranked, so an operator's next strokes go where they teach the most.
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
    /// Taught-like, but a kind of ground on a painted frame that no stroke touched
    /// ([`crate::kinds`]): the operator never said what it is.
    Unpainted,
    /// Taught ground, but the model cannot tell which class (confidence below
    /// [`SuggestParams::unsure_below`]).
    Unsure,
}

impl Why {
    pub fn name(self) -> &'static str {
        match self {
            Why::Untaught => "untaught",
            Why::Unpainted => "unpainted",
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
    /// unpainted: 1; unsure: how far the confidence falls below its threshold, over that
    /// threshold).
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

/// One frame as the suggestions see it.
#[derive(Clone, Copy)]
pub struct Looked<'a> {
    pub labels: &'a LabelImage,
    /// Per pixel, whether it lies in a kind of ground no stroke touched and is labelled
    /// drivable ([`crate::kinds::unpainted`]); `None` for a frame nobody painted.
    pub unpainted: Option<&'a [bool]>,
}

impl<'a> From<&'a LabelImage> for Looked<'a> {
    fn from(labels: &'a LabelImage) -> Self {
        Looked { labels, unpainted: None }
    }
}

/// A pixel's severity and reason, if it is flagged.
fn flag(frame: &Looked, i: usize, p: &SuggestParams) -> Option<(Why, f64)> {
    let labels = frame.labels;
    let novelty = labels.novelty[i];
    if novelty.is_nan() || novelty > p.untaught_above {
        let excess = if novelty.is_finite() { (novelty / p.untaught_above) as f64 } else { 4.0 };
        return Some((Why::Untaught, excess.min(4.0)));
    }
    if frame.unpainted.is_some_and(|u| u[i]) {
        return Some((Why::Unpainted, 1.0));
    }
    let confidence = labels.confidence[i];
    (confidence < p.unsure_below).then(|| (Why::Unsure, ((p.unsure_below - confidence) / p.unsure_below) as f64))
}

/// The regions of `frames` to paint next, best first, at most `p.top`.
pub fn suggest(frames: &[Looked], p: &SuggestParams) -> Vec<Suggestion> {
    let mut all: Vec<Suggestion> = frames.iter().enumerate().flat_map(|(k, l)| regions(k, l, p)).collect();
    all.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.frame.cmp(&b.frame)).then(a.bbox.cmp(&b.bbox)));
    all.truncate(p.top);
    all
}

/// Every reason, the one that wins a tie first.
const REASONS: [Why; 3] = [Why::Untaught, Why::Unpainted, Why::Unsure];

/// Block state: its reason (the majority's; ties go untaught, unpainted, unsure), flagged
/// pixel count and summed severity.
#[derive(Clone, Copy)]
struct Block {
    why: Option<Why>,
    pixels: usize,
    severity: f64,
}

fn regions(frame: usize, looked: &Looked, p: &SuggestParams) -> Vec<Suggestion> {
    let l = looked.labels;
    let b = p.block_px.max(1);
    let (bw, bh) = (l.width.div_ceil(b), l.height.div_ceil(b));
    let mut blocks = vec![Block { why: None, pixels: 0, severity: 0.0 }; bw * bh];
    for (bi, block) in blocks.iter_mut().enumerate() {
        let (bx, by) = (bi % bw, bi / bw);
        // Per reason (in `REASONS` order): flagged pixels and their summed severity.
        let (mut count, mut severity, mut area) = ([0usize; 3], [0.0f64; 3], 0);
        for y in by * b..((by + 1) * b).min(l.height) {
            for x in bx * b..((bx + 1) * b).min(l.width) {
                area += 1;
                if let Some((why, s)) = flag(looked, y * l.width + x, p) {
                    let r = REASONS.iter().position(|&w| w == why).expect("every reason listed");
                    (count[r], severity[r]) = (count[r] + 1, severity[r] + s);
                }
            }
        }
        if 2 * count.iter().sum::<usize>() >= area.max(1) {
            // The most counted reason; `max_by_key` keeps the last of equals, hence `rev`.
            let r = (0..REASONS.len()).rev().max_by_key(|&r| count[r]).expect("reasons");
            *block = Block { why: Some(REASONS[r]), pixels: area, severity: severity[r] / count[r] as f64 };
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
        let s = suggest(&[(&l).into(), (&l2).into()], &SuggestParams::default());
        assert_eq!(s.len(), 2, "{s:?}");
        assert_eq!((s[0].frame, s[0].why, s[0].bbox, s[0].pixels), (0, Why::Untaught, (8, 8, 32, 24), 24 * 16));
        assert_eq!((s[1].why, s[1].bbox, s[1].pixels), (Why::Unsure, (40, 32, 56, 40), 16 * 8));
        assert!(s[0].score > s[1].score);
        let (cx, cy) = s[0].centre;
        assert!((8..32).contains(&cx) && (8..24).contains(&cy), "{:?}", s[0].centre);
        // Nothing flagged: nothing to suggest; and `top` cuts the list.
        assert!(suggest(&[(&l2).into()], &SuggestParams::default()).is_empty());
        assert_eq!(suggest(&[(&l).into()], &SuggestParams { top: 1, ..Default::default() }).len(), 1);
    }

    #[test]
    fn unpainted_kinds_are_asked_about_where_novelty_is_silent() {
        let l = frame((8, 8, 32, 24), (0, 0, 0, 0));
        // Kinds no stroke touched: the lower-right rectangle, and the top-left one that holds
        // the untaught rectangle.
        let unpainted: Vec<bool> =
            (0..64 * 48).map(|k| (k % 64 >= 40 && k / 64 >= 32) || (k % 64 < 32 && k / 64 < 24)).collect();
        let s = suggest(&[Looked { labels: &l, unpainted: Some(&unpainted) }], &SuggestParams::default());
        // Novelty wins where both hold; the rest of each kind is asked about as unpainted.
        let found: Vec<_> = s.iter().map(|s| (s.why, s.bbox, s.pixels)).collect();
        assert_eq!(
            found,
            [
                (Why::Untaught, (8, 8, 32, 24), 24 * 16),
                (Why::Unpainted, (0, 0, 32, 24), 32 * 24 - 24 * 16),
                (Why::Unpainted, (40, 32, 64, 48), 24 * 16)
            ]
        );
        // Without the kinds, only the untaught region.
        assert_eq!(suggest(&[(&l).into()], &SuggestParams::default()).len(), 1);
    }
}
