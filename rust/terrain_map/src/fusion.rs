//! The paper's fusion rule (§2, §5.2), per cell:
//! - stereo height above the override height → lethal, whatever the ConvNet says;
//! - otherwise (below it, or no stereo height at all — textureless ground) → the ConvNet's label;
//! - no confident ConvNet label → the stereo-only rule (obstacle above the stereo-only height);
//! - neither → unknown.

use terrain_core::cost::{FREE, LETHAL, UNKNOWN};

/// What is known about one cell.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CellEvidence {
    /// Highest stereo point above the ground in the cell [m], if stereo saw it.
    pub stereo_height_m: Option<f32>,
    /// The classifier's cost for the cell (0 free … 100 lethal), with its confidence [0..1] and
    /// novelty (1 = as far from the strokes as they are from each other).
    pub classifier: Option<ClassifierVote>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassifierVote {
    pub cost: u8,
    pub confidence: f32,
    pub novelty: f32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// Stereo-only obstacle height (§2: 4 cm, the CoroBot's clearance) [m].
    pub stereo_obstacle_height_m: f32,
    /// Height above which stereo overrides the ConvNet (§5.2: typically 15 cm) [m].
    pub override_height_m: f32,
    /// Classifier votes below this confidence, or above this novelty, are not used.
    pub min_confidence: f32,
    pub max_novelty: f32,
}

impl Default for FusionParams {
    /// The defaults the layers declare (`crate::layers::fusion`).
    fn default() -> Self {
        crate::layers::LayerParams::default().fusion
    }
}

/// Which rule decided a cell (for the status line and the stereo-only map).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    StereoOverride,
    Classifier,
    StereoOnly,
    Unknown,
}

/// The fused cost of a cell on costmap_2d's scale, and which rule gave it.
pub fn fuse(e: &CellEvidence, p: &FusionParams) -> (i8, Decision) {
    if let Some(h) = e.stereo_height_m {
        if h > p.override_height_m {
            return (LETHAL, Decision::StereoOverride);
        }
    }
    if let Some(v) = e.classifier {
        if v.confidence >= p.min_confidence && v.novelty <= p.max_novelty {
            return (v.cost.min(LETHAL as u8) as i8, Decision::Classifier);
        }
    }
    match e.stereo_height_m {
        Some(h) if h > p.stereo_obstacle_height_m => (LETHAL, Decision::StereoOnly),
        Some(_) => (FREE, Decision::StereoOnly),
        None => (UNKNOWN, Decision::Unknown),
    }
}

/// The stereo-only map's rule (§2): obstacle above the stereo-only height, else free.
pub fn stereo_only(e: &CellEvidence, p: &FusionParams) -> i8 {
    match e.stereo_height_m {
        Some(h) if h > p.stereo_obstacle_height_m => LETHAL,
        Some(_) => FREE,
        None => UNKNOWN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vote(cost: u8) -> Option<ClassifierVote> {
        Some(ClassifierVote { cost, confidence: 0.95, novelty: 0.5 })
    }

    #[test]
    fn the_papers_rule() {
        let p = FusionParams::default();
        // A 30 cm box is lethal even if the ConvNet calls it drivable.
        assert_eq!(
            fuse(&CellEvidence { stereo_height_m: Some(0.30), classifier: vote(0) }, &p),
            (LETHAL, Decision::StereoOverride)
        );
        // Tall grass (10 cm: an obstacle to stereo alone) taught drivable is free.
        let grass = CellEvidence { stereo_height_m: Some(0.10), classifier: vote(0) };
        assert_eq!(fuse(&grass, &p), (FREE, Decision::Classifier));
        assert_eq!(stereo_only(&grass, &p), LETHAL);
        // A flat mud puddle (0 cm: drivable to stereo alone) taught obstacle is lethal.
        let mud = CellEvidence { stereo_height_m: Some(0.0), classifier: vote(100) };
        assert_eq!(fuse(&mud, &p), (LETHAL, Decision::Classifier));
        assert_eq!(stereo_only(&mud, &p), FREE);
        // Textureless ground: no stereo height, the ConvNet decides.
        assert_eq!(
            fuse(&CellEvidence { stereo_height_m: None, classifier: vote(0) }, &p),
            (FREE, Decision::Classifier)
        );
        // Neither: unknown.
        assert_eq!(fuse(&CellEvidence::default(), &p), (UNKNOWN, Decision::Unknown));
    }

    #[test]
    fn unsure_or_novel_votes_are_not_guesses() {
        let p = FusionParams::default();
        let unsure = Some(ClassifierVote { cost: 0, confidence: 0.5, novelty: 0.5 });
        let novel = Some(ClassifierVote { cost: 0, confidence: 0.99, novelty: 10.0 });
        assert_eq!(fuse(&CellEvidence { stereo_height_m: None, classifier: unsure }, &p), (UNKNOWN, Decision::Unknown));
        assert_eq!(fuse(&CellEvidence { stereo_height_m: None, classifier: novel }, &p).0, UNKNOWN);
        // With stereo there, the stereo-only rule takes over.
        assert_eq!(
            fuse(&CellEvidence { stereo_height_m: Some(0.08), classifier: novel }, &p),
            (LETHAL, Decision::StereoOnly)
        );
    }
}
