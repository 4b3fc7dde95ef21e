//! Writes the sample drive's taught model (strokes on frame `TEACH_FRAME`, as the demo teaches)
//! to `data/generated/sample_model.json`, unless it is already there and newer than the bag:
//! `replay.launch` starts the classifier with it, so the shipped bag shows labels out of the box.
//!
//!   sample_model [--out PATH]

use anyhow::{Context, Result};
use terrain_replay::sample;
use terrain_sim::truth::TruthSet;

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let out = match (args.next().as_deref(), args.next()) {
        (Some("--out"), Some(p)) => p.into(),
        (None, _) => sample::generated_dir().join("sample_model.json"),
        _ => anyhow::bail!("usage: sample_model [--out PATH]"),
    };
    let (bag, truth_dir) = sample::ensure_sample(|_, _| {})?;
    let modified = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    if let (Some(m), Some(b)) = (modified(&out), modified(&bag)) {
        if m >= b {
            println!("sample model up to date: {}", out.display());
            return Ok(());
        }
    }
    let model = sample::teach_model(&bag, &TruthSet::open(&truth_dir)?, sample::TEACH_FRAME)?;
    model.save(&out).with_context(|| format!("writing {}", out.display()))?;
    println!(
        "taught the sample model on frame {} ({} stroked pixels): {}",
        sample::TEACH_FRAME,
        model.trained_pixels,
        out.display()
    );
    Ok(())
}
