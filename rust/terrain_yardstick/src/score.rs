//! Scoring as the eval-kit's `score.py` scores: per frame, over the pixels whose truth is a
//! drivable or an obstacle id (inside the ROI, if any), IoU(drivable), IoU(obstacle) and their
//! mean (a class absent from both truth and prediction has no IoU and is left out of the
//! mean); a predicted value other than 1 or 2 on a scored pixel counts wrong.

use crate::strokes::Roi;

/// Raw counts of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Counts {
    pub scored: usize,
    pub correct: usize,
    /// Scored pixels predicted [`terrain_learn::classify::UNTAUGHT`].
    pub untaught: usize,
    pub inter: [usize; 2],
    pub union: [usize; 2],
}

/// Predicted ids: 1 drivable, 2 obstacle.
pub fn counts(pred: &[u8], truth: &[u8], width: usize, drivable: &[u8], obstacle: &[u8], roi: Option<Roi>) -> Counts {
    let height = truth.len() / width.max(1);
    let mut c = Counts::default();
    for (k, (&p, &t)) in pred.iter().zip(truth).enumerate() {
        let (gd, go) = (drivable.contains(&t), obstacle.contains(&t));
        if !(gd || go) || roi.is_some_and(|r| !r.contains(k % width, k / width, width, height)) {
            continue;
        }
        c.scored += 1;
        c.untaught += (p == terrain_learn::classify::UNTAUGHT) as usize;
        let (pd, po) = (p == 1, p == 2);
        c.correct += ((pd && gd) || (po && go)) as usize;
        for (i, (pp, gg)) in [(pd, gd), (po, go)].into_iter().enumerate() {
            c.inter[i] += (pp && gg) as usize;
            c.union[i] += (pp || gg) as usize;
        }
    }
    c
}

impl Counts {
    /// IoU of drivable and of obstacle (`None` where neither truth nor prediction has it).
    pub fn iou(&self) -> [Option<f64>; 2] {
        std::array::from_fn(|i| (self.union[i] > 0).then(|| self.inter[i] as f64 / self.union[i] as f64))
    }

    /// The mean of the IoUs there are (`None` if neither).
    pub fn miou(&self) -> Option<f64> {
        let v: Vec<f64> = self.iou().into_iter().flatten().collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
}

/// The mean of the values there are (the eval-kit's NaN-aware mean over frames).
pub fn mean_of(values: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.into_iter().flatten().collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn as_the_eval_kit_scores() {
        // 4×1: truth drivable, drivable, obstacle, ignore (9); prediction 1, 0, 2, 1.
        let c = counts(&[1, 0, 2, 1], &[1, 1, 2, 9], 4, &[1], &[2], None);
        assert_eq!(c, Counts { scored: 3, correct: 2, untaught: 0, inter: [1, 1], union: [2, 1] });
        assert_eq!(counts(&[255, 1], &[1, 9], 2, &[1], &[2], None).untaught, 1);
        assert_eq!(c.iou(), [Some(0.5), Some(1.0)]);
        assert_eq!(c.miou(), Some(0.75));
        // No obstacle anywhere: the mean is drivable's alone.
        assert_eq!(counts(&[1, 1], &[1, 1], 2, &[1], &[2], None).miou(), Some(1.0));
        // Only the right half scored.
        let c = counts(&[2, 2, 1, 1], &[1, 1, 1, 1], 4, &[1], &[2], Some(Roi::RIGHT_HALF));
        assert_eq!((c.scored, c.miou()), (2, Some(1.0)));
        assert_eq!(mean_of([Some(1.0), None, Some(0.5)]), Some(0.75));
    }
}
