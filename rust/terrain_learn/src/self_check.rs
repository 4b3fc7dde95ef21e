//! A self-check before a push (#36): cross-validation over the strokes. Each stroke (a
//! connected run of one class in a stroke mask) is left out in turn, a model is trained on the
//! others exactly as the real one was, and the pixels of the stroke left out are labelled by
//! it. The share it gets right, over the strokes, is what the model can be expected to do on
//! ground like the strokes' but not stroked; a class whose left-out strokes come out wrong was
//! painted where its kinds of ground differ, and wants more strokes.
//!
//! A class painted in one stroke cannot be checked so (without it the class is never taught):
//! the check says so rather than guess. Beside it, [`coverage`]: how much of what the painted
//! frames show of each class lies within its strokes' own spread.

use crate::classify::{classify, Abstain, LabelImage};
use crate::frame::FrameFeatures;
use crate::model::{ClassInfo, FitError, Model};
use crate::training_samples::Samples;
use terrain_features::backbone::Backbone;

/// One stroke: its frame (index into the frames checked), class and pixels (`y * width + x`).
#[derive(Debug, Clone, PartialEq)]
pub struct Stroke {
    pub frame: usize,
    pub class: u8,
    pub pixels: Vec<usize>,
}

/// The strokes of a mask (class ids, 0 none): its 8-connected runs of one class, largest first.
pub fn strokes_of(mask: &[u8], width: usize, frame: usize) -> Vec<Stroke> {
    let mut out: Vec<Stroke> = crate::flood::runs(width, mask.len(), true, |k| (mask[k] != 0).then_some(mask[k]))
        .into_iter()
        .map(|(class, pixels)| Stroke { frame, class, pixels })
        .collect();
    out.sort_by(|a, b| b.pixels.len().cmp(&a.pixels.len()).then(a.pixels[0].cmp(&b.pixels[0])));
    out
}

/// A class's part of the check.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassCheck {
    pub class: u8,
    /// Its strokes, and how many of them were left out and labelled.
    pub strokes: usize,
    pub checked: usize,
    /// Mean over its checked strokes of the share of the stroke's pixels labelled its class
    /// by the model trained without it (`None`: none checked).
    pub accuracy: Option<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SelfCheck {
    pub classes: Vec<ClassCheck>,
}

impl SelfCheck {
    /// The expected accuracy: the mean over classes of their accuracy (each class weighs the
    /// same, as the head's training does), over the classes that could be checked.
    pub fn expected_accuracy(&self) -> Option<f64> {
        let v: Vec<f64> = self.classes.iter().filter_map(|c| c.accuracy).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// What an operator should hear before pushing: one line per class that could not be
    /// checked or came out below `min_accuracy`, naming it (`names`: the class table).
    pub fn warnings(&self, names: &[ClassInfo], min_accuracy: f64) -> Vec<String> {
        let name = |id: u8| names.iter().find(|c| c.id == id).map_or(format!("class {id}"), |c| c.name.clone());
        self.classes
            .iter()
            .filter_map(|c| match c.accuracy {
                None => Some(format!(
                    "{} has {} stroke{}: nothing to check it against; paint it in another place too",
                    name(c.class),
                    c.strokes,
                    if c.strokes == 1 { "" } else { "s" }
                )),
                Some(a) if a < min_accuracy => Some(format!(
                    "{}: a model trained without one of its strokes labels only {:.0} % of that stroke {}; its strokes \
                     lie on ground that looks different: paint more of each kind",
                    name(c.class),
                    a * 100.0,
                    name(c.class)
                )),
                Some(_) => None,
            })
            .collect()
    }
}

/// A class whose left-out strokes come out below this is warned about.
pub const WARN_BELOW: f64 = 0.7;

/// How much of what a frame shows of a class its strokes cover: of the pixels the model labels
/// the class on the stroked frames, the share within the strokes' own spread (novelty ≤ 1,
/// `crate::novelty`: as near a taught feature as the taught pixels are to each other).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coverage {
    pub class: u8,
    /// Pixels labelled the class, and of them those within the strokes' spread.
    pub labelled: usize,
    pub familiar: usize,
}

impl Coverage {
    pub fn share(&self) -> f64 {
        self.familiar as f64 / self.labelled.max(1) as f64
    }
}

/// A class whose strokes cover less than this share of what the frames show of it is warned
/// about.
pub const COVERAGE_WARN_BELOW: f64 = 0.5;

/// The coverage of each of the model's classes on the frames it was taught on, from its labels
/// of them with every pixel given a class (`classify` with [`Abstain::default`]).
pub fn coverage(model: &Model, taught: &[&LabelImage]) -> Vec<Coverage> {
    let mut out: Vec<Coverage> =
        model.head.classes.iter().map(|&class| Coverage { class, labelled: 0, familiar: 0 }).collect();
    for l in taught {
        for (&label, &novelty) in l.label.iter().zip(&l.novelty) {
            if let Some(c) = out.iter_mut().find(|c| c.class == label) {
                c.labelled += 1;
                c.familiar += (novelty <= 1.0) as usize;
            }
        }
    }
    out
}

/// One line per class whose strokes cover too little of it (`names`: the class table).
pub fn coverage_warnings(cov: &[Coverage], names: &[ClassInfo]) -> Vec<String> {
    cov.iter()
        .filter(|c| c.labelled > 0 && c.share() < COVERAGE_WARN_BELOW)
        .map(|c| {
            let name = names.iter().find(|k| k.id == c.class).map_or(format!("class {}", c.class), |k| k.name.clone());
            format!(
                "{name}: only {:.0} % of what the model calls {name} on the frames you painted looks like your {name}                  strokes; paint its other kinds",
                c.share() * 100.0
            )
        })
        .collect()
}

/// Leave-one-stroke-out over `frames` (each described frame with its stroke mask), training as
/// [`Model::fit`] does with `max_per_class` pixels per class and frame. At most `max_strokes`
/// strokes are left out (the largest), so the check's cost is bounded; `progress(done, total)`
/// after each.
pub fn leave_one_stroke_out(
    backbone: &dyn Backbone,
    frames: &[(&FrameFeatures, &[u8])],
    classes: &[ClassInfo],
    max_per_class: usize,
    max_strokes: usize,
    mut progress: impl FnMut(usize, usize),
) -> Result<SelfCheck, FitError> {
    let mut strokes: Vec<Stroke> =
        frames.iter().enumerate().flat_map(|(i, (f, mask))| strokes_of(mask, f.width, i)).collect();
    let mut per_class: std::collections::BTreeMap<u8, usize> = Default::default();
    for s in &strokes {
        *per_class.entry(s.class).or_default() += 1;
    }
    // Only strokes whose class has another one to learn from can be left out.
    strokes.retain(|s| per_class[&s.class] > 1);
    strokes.sort_by_key(|s| std::cmp::Reverse(s.pixels.len()));
    strokes.truncate(max_strokes);
    let mut scores: std::collections::BTreeMap<u8, Vec<f64>> = Default::default();
    let total = strokes.len();
    // Each frame's samples with all its strokes, gathered once: a stroke left out changes only
    // its own frame's.
    let whole: Vec<Samples> = frames
        .iter()
        .map(|(f, mask)| {
            let mut s = Samples::default();
            s.add_frame(f, mask, max_per_class);
            s
        })
        .collect();
    for (done, s) in strokes.iter().enumerate() {
        let mut samples = Samples::default();
        for (i, (f, mask)) in frames.iter().enumerate() {
            if i == s.frame {
                let mut without = mask.to_vec();
                s.pixels.iter().for_each(|&k| without[k] = 0);
                samples.add_frame(f, &without, max_per_class);
            } else {
                samples.extend(&whole[i]);
            }
        }
        let model = Model::fit(backbone, &samples, classes.to_vec(), None)?;
        let labels = classify(&model, frames[s.frame].0, Abstain::default());
        let right = s.pixels.iter().filter(|&&k| labels.label[k] == s.class).count();
        scores.entry(s.class).or_default().push(right as f64 / s.pixels.len() as f64);
        progress(done + 1, total);
    }
    let classes = per_class
        .iter()
        .map(|(&class, &n)| {
            let v = scores.get(&class);
            ClassCheck {
                class,
                strokes: n,
                checked: v.map_or(0, Vec::len),
                accuracy: v.map(|v| v.iter().sum::<f64>() / v.len() as f64),
            }
        })
        .collect();
    Ok(SelfCheck { classes })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strokes_are_connected_runs_of_one_class() {
        // 6×3: a class-1 run touching a class-2 run, a diagonal class-1 pair, a lone class-1 dot.
        #[rustfmt::skip]
        let mask = [
            1, 1, 2, 0, 0, 1,
            0, 0, 2, 0, 1, 0,
            1, 0, 0, 0, 0, 0,
        ];
        let s = strokes_of(&mask, 6, 3);
        let shape: Vec<(u8, Vec<usize>)> = s
            .iter()
            .map(|s| {
                (s.class, {
                    let mut p = s.pixels.clone();
                    p.sort();
                    p
                })
            })
            .collect();
        assert_eq!(shape, vec![(1, vec![0, 1]), (2, vec![2, 8]), (1, vec![5, 10]), (1, vec![12])]);
        assert!(s.iter().all(|s| s.frame == 3));
    }

    #[test]
    fn warnings_name_the_unchecked_and_the_unreliable() {
        let c = SelfCheck {
            classes: vec![
                ClassCheck { class: 1, strokes: 4, checked: 4, accuracy: Some(0.95) },
                ClassCheck { class: 2, strokes: 3, checked: 3, accuracy: Some(0.4) },
                ClassCheck { class: 3, strokes: 1, checked: 0, accuracy: None },
            ],
        };
        assert!((c.expected_accuracy().unwrap() - 0.675).abs() < 1e-9);
        let names = crate::model::default_classes();
        let w = c.warnings(&names, WARN_BELOW);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].starts_with("obstacle: a model trained without one of its strokes labels only 40 %"), "{w:?}");
        assert!(w[1].starts_with("class 3 has 1 stroke: nothing to check it against"), "{w:?}");
    }
}
