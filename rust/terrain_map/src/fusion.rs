//! The paper's fusion rule (§2, §5.2), per cell:
//! - stereo height above the override height → lethal, whatever the ConvNet says;
//! - otherwise (below it, or no stereo height at all — textureless ground) → the ConvNet's label;
//!   where the ConvNet says the ground is like nothing it was taught, the untaught cost (#36:
//!   untaught ground is never silently drivable, whatever stereo's flat ground suggests);
//! - no confident ConvNet label → the stereo-only rule (obstacle above the stereo-only height);
//! - neither → unknown.

use terrain_core::cost::{FREE, LETHAL, UNKNOWN};

/// What is known about one cell.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CellEvidence {
    /// Highest stereo point above the ground in the cell [m], if stereo saw it.
    pub stereo_height_m: Option<f32>,
    /// The classifier's vote for the cell.
    pub classifier: Option<ClassifierVote>,
}

/// What the classifier says of a cell: the cost of the class it chose (0 free … 100 lethal)
/// with its probability [0..1], or that the ground there is like nothing it was taught.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassifierVote {
    pub cost: u8,
    pub confidence: f32,
    /// Like nothing taught: the cell takes the untaught cost, whatever `cost` and `confidence`.
    pub untaught: bool,
}

impl ClassifierVote {
    /// A vote for a class of cost `cost`, chosen at probability `confidence`.
    pub fn class(cost: u8, confidence: f32) -> ClassifierVote {
        ClassifierVote { cost, confidence, untaught: false }
    }

    /// A vote that the ground is untaught, from a pixel whose best class had probability
    /// `confidence` (what orders it against the cell's other votes; of equally sure ones the
    /// untaught, counted lethal, stays).
    pub fn untaught(confidence: f32) -> ClassifierVote {
        ClassifierVote { cost: LETHAL as u8, confidence, untaught: true }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// Stereo-only obstacle height (§2: 4 cm, the CoroBot's clearance) [m].
    pub stereo_obstacle_height_m: f32,
    /// Height above which stereo overrides the ConvNet (§5.2: typically 15 cm) [m].
    pub override_height_m: f32,
    /// Classifier votes below this confidence are not used.
    pub min_confidence: f32,
    /// The cost of a cell the classifier calls untaught (costmap_2d scale).
    pub untaught_cost: i8,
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
    Untaught,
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
        if v.untaught {
            return (p.untaught_cost, Decision::Untaught);
        }
        if v.confidence >= p.min_confidence {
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
        Some(ClassifierVote::class(cost, 0.95))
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
    fn unsure_votes_are_not_guesses() {
        let p = FusionParams::default();
        let unsure = Some(ClassifierVote::class(0, 0.5));
        assert_eq!(fuse(&CellEvidence { stereo_height_m: None, classifier: unsure }, &p), (UNKNOWN, Decision::Unknown));
        // With stereo there, the stereo-only rule takes over.
        assert_eq!(
            fuse(&CellEvidence { stereo_height_m: Some(0.08), classifier: unsure }, &p),
            (LETHAL, Decision::StereoOnly)
        );
    }

    #[test]
    fn untaught_ground_takes_its_own_cost_and_stereo_still_overrides() {
        let p = FusionParams::default();
        assert_eq!(p.untaught_cost, LETHAL, "cautious by default");
        let untaught = Some(ClassifierVote::untaught(0.3));
        // Flat to stereo, or not seen by it: untaught is never taken for drivable (and is no
        // unsure vote, whatever its class's probability).
        for h in [None, Some(0.0), Some(0.10)] {
            assert_eq!(
                fuse(&CellEvidence { stereo_height_m: h, classifier: untaught }, &p),
                (LETHAL, Decision::Untaught),
                "{h:?}"
            );
        }
        let lenient = FusionParams { untaught_cost: 60, ..p };
        assert_eq!(
            fuse(&CellEvidence { stereo_height_m: Some(0.0), classifier: untaught }, &lenient),
            (60, Decision::Untaught)
        );
        // A tall thing is lethal whatever the classifier says.
        assert_eq!(
            fuse(&CellEvidence { stereo_height_m: Some(0.3), classifier: untaught }, &lenient),
            (LETHAL, Decision::StereoOverride)
        );
    }
}
