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
    if !bag.exists() || !truth.join("scene.json").exists() {
        simulate(&SimConfig::default(), &dir, SAMPLE_NAME, &mut progress)?;
    }
    Ok((bag.canonicalize()?, truth.canonicalize()?))
}
