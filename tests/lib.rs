//! Fixtures the cross-crate tests share (as nav2's `testing_helper.hpp`); the replay harness
//! itself (graphs, replays, the sample) lives in terrain_replay.

use std::path::PathBuf;
use terrain_replay::sample;
use terrain_sim::truth::TruthSet;

/// The model version `push_model` says was acknowledged ("acknowledged: model <version> …"),
/// wherever that line is in `text`.
pub fn acknowledged_version(text: &str) -> Option<&str> {
    text.split("acknowledged: model ").nth(1)?.split_whitespace().next()
}

/// What a replay test opens with: the sample bag (simulated first if missing), its truth, and a
/// fresh work folder of the test's own.
pub struct Sample {
    pub bag: PathBuf,
    pub truth: TruthSet,
    pub work: PathBuf,
}

impl Sample {
    /// `name` keeps the tests' folders apart: `terrain_nav_<name>_<pid>` under the temp dir.
    pub fn open(name: &str) -> Self {
        let (bag, truth_dir) = sample::ensure_sample(|_, _| {}).unwrap();
        let truth = TruthSet::open(&truth_dir).unwrap();
        let work = std::env::temp_dir().join(format!("terrain_nav_{name}_{}", std::process::id()));
        std::fs::create_dir_all(&work).unwrap();
        Sample { bag, truth, work }
    }

    /// Saves `model` in the work folder as `file`; returns its path.
    pub fn save(&self, model: &terrain_learn::Model, file: &str) -> PathBuf {
        let path = self.work.join(file);
        model.save(&path).unwrap();
        path
    }
}
