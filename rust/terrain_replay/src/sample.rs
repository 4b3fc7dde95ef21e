//! The shipped sample: the simulator's default drive, generated on first use (setup does it) into
//! `data/generated/`, the embedded default of the demo and the replay tests.

use anyhow::Result;
use std::path::{Path, PathBuf};
use terrain_sim::{simulate, SimConfig};

pub const SAMPLE_NAME: &str = "sample";

/// `<repo>/data/generated`, from this crate's location (tests and the demo run from anywhere).
pub fn generated_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/generated")
}

/// Paths of the sample bag and its truth folder, simulating them first if either is missing.
pub fn ensure_sample(mut progress: impl FnMut(usize, usize)) -> Result<(PathBuf, PathBuf)> {
    let dir = generated_dir();
    let bag = dir.join(format!("{SAMPLE_NAME}.bag"));
    let truth = dir.join(format!("{SAMPLE_NAME}_truth"));
    if !bag.exists() || !terrain_sim::truth::is_current(&truth) {
        simulate(&SimConfig::default(), &dir, SAMPLE_NAME, &mut progress)?;
    }
    Ok((bag.canonicalize()?, truth.canonicalize()?))
}

/// The frame of the sample drive the demo and tests teach on (t = 2 s: path, grass, tall grass
/// and a mud puddle in view).
pub const TEACH_FRAME: usize = 20;

/// Teaches a model as a person would on the sample: synthetic strokes (≤ 2 % of the pixels,
/// from the truth classes) on the left image of frame `frame` as the bag has it.
pub fn teach_model(bag: &Path, truth: &terrain_sim::truth::TruthSet, frame: usize) -> Result<terrain_learn::Model> {
    use terrain_ros::msgs::sensor_msgs::Image;
    let stamp = truth.stamp(frame);
    let mut rgb = None;
    for m in terrain_bag::BagReader::open(bag)? {
        let m = m?;
        if m.topic == terrain_sim::topics::LEFT_IMAGE && m.time == stamp {
            let img: Image = terrain_ros::convert::decode(&m.data)?;
            rgb = Some(terrain_ros::convert::rgb_from_image(&img)?);
            break;
        }
    }
    let Some((w, h, rgb)) = rgb else { anyhow::bail!("{} has no left image at frame {frame}", bag.display()) };
    let mask = terrain_sim::strokes::strokes(&truth.class(frame)?, w, 0.02, 12345);
    let backbone = terrain_features::backbone::EfficientNetFeatures::load(&terrain_features::backbone::default_weights())?;
    use terrain_features::backbone::Backbone;
    let mut samples = terrain_learn::Samples::default();
    samples.add_frame(&backbone.features(&rgb, w, h), &mask, w, 5000);
    Ok(terrain_learn::Model::fit(&backbone, &samples, terrain_learn::model::default_classes(), None)?)
}
